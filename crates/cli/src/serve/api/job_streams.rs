//! Jobs: their list, their state, their event streams (SSE) and cancel.

use super::*;

pub(super) async fn list_jobs(State(app): State<Shared>) -> Json<Value> {
    Json(Value::Array(
        app.jobs.all().iter().map(|j| j.summary(false)).collect(),
    ))
}

pub(super) fn find_job(app: &Shared, id: u64) -> ApiResult<Arc<Job>> {
    app.jobs
        .get(id)
        .ok_or_else(|| ApiError::not_found(format!("no job {id}")))
}

pub(super) async fn job(State(app): State<Shared>, Path(id): Path<u64>) -> ApiResult<Json<Value>> {
    Ok(Json(find_job(&app, id)?.summary(true)))
}

pub(super) async fn cancel_job(
    State(app): State<Shared>,
    Path(id): Path<u64>,
) -> ApiResult<Json<Value>> {
    let job = find_job(&app, id)?;
    job.cancel();
    Ok(Json(job.summary(false)))
}

#[derive(Deserialize)]
pub(super) struct Since {
    /// Events already received.
    #[serde(default)]
    from: usize,
}

/// A job's events as they come: `epochs` (a batch of epoch records) and at the end one
/// `end` with the job's status and report.
pub(super) async fn job_events(
    State(app): State<Shared>,
    Path(id): Path<u64>,
    Query(f): Query<Since>,
) -> ApiResult<Sse<impl Stream<Item = Result<Event, Infallible>>>> {
    let job = find_job(&app, id)?;
    let changes = job.subscribe();
    let stream = stream::unfold(
        (job, changes, f.from, false),
        |(job, mut changes, sent, ended)| async move {
            if ended {
                return None;
            }
            loop {
                let (events, status) = job.since(sent);
                if !events.is_empty() {
                    let sent = sent + events.len();
                    let event = Event::default()
                        .event("epochs")
                        .id(sent.to_string())
                        .data(Value::Array(events).to_string());
                    tokio::time::sleep(STREAM_BATCH).await;
                    return Some((Ok(event), (job, changes, sent, false)));
                }
                if status.finished() {
                    let event = Event::default()
                        .event("end")
                        .data(job.summary(false).to_string());
                    return Some((Ok(event), (job, changes, sent, true)));
                }
                if changes.changed().await.is_err() {
                    return None;
                }
            }
        },
    );
    Ok(Sse::new(stream).keep_alive(KeepAlive::default()))
}
