//! Long jobs (training runs) on worker threads: each keeps its events (one per epoch), its
//! report and its end, and wakes whoever streams it. Cancel is a flag the training observer
//! reads every epoch.

use serde::Serialize;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};
use tokio::sync::watch;

/// How a job stands.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "state")]
pub enum Status {
    Queued,
    Running,
    Done { result: Value },
    Failed { message: String },
}

impl Status {
    pub fn finished(&self) -> bool {
        matches!(self, Status::Done { .. } | Status::Failed { .. })
    }
}

struct State {
    status: Status,
    events: Vec<Value>,
    report: String,
}

pub struct Job {
    pub id: u64,
    pub kind: &'static str,
    pub title: String,
    pub started: u64,
    cancel: AtomicBool,
    state: Mutex<State>,
    /// Bumped on every change, so a stream waits instead of polling.
    changed: watch::Sender<u64>,
}

impl Job {
    /// Asks the job to stop at its next epoch.
    pub fn cancel(&self) {
        self.cancel.store(true, Ordering::Relaxed);
    }

    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// Records one event (an epoch) for the streams.
    pub fn push(&self, event: Value) {
        self.lock().events.push(event);
        self.changed.send_modify(|v| *v += 1);
    }

    fn set(&self, status: Status, report: Option<String>) {
        {
            let mut s = self.lock();
            s.status = status;
            if let Some(r) = report {
                s.report = r;
            }
        }
        self.changed.send_modify(|v| *v += 1);
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        // A worker that panicked while holding the lock leaves its data usable.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The events from `from` on, and the status.
    pub fn since(&self, from: usize) -> (Vec<Value>, Status) {
        let s = self.lock();
        (
            s.events
                .get(from..)
                .map(<[Value]>::to_vec)
                .unwrap_or_default(),
            s.status.clone(),
        )
    }

    pub fn subscribe(&self) -> watch::Receiver<u64> {
        self.changed.subscribe()
    }

    /// The job as the API lists it; with its events when `events`.
    pub fn summary(&self, events: bool) -> Value {
        let s = self.lock();
        let mut v = json!({
            "id": self.id,
            "kind": self.kind,
            "title": self.title,
            "started": self.started,
            "status": s.status,
            "events": s.events.len(),
            "report": s.report,
            "cancel_requested": self.cancelled(),
        });
        if events {
            v["event_list"] = Value::Array(s.events.clone());
        }
        v
    }
}

/// What a job's work returns: its result, and the report it wrote.
pub type Outcome = (Result<Value, String>, String);

pub struct Jobs {
    next: AtomicU64,
    jobs: Mutex<BTreeMap<u64, Arc<Job>>>,
    /// Jobs running now, at most `workers`; the others wait their turn.
    running: Arc<(Mutex<usize>, Condvar)>,
    workers: usize,
}

impl Jobs {
    pub fn new(workers: usize) -> Jobs {
        Jobs {
            next: AtomicU64::new(1),
            jobs: Mutex::new(BTreeMap::new()),
            running: Arc::new((Mutex::new(0), Condvar::new())),
            workers: workers.max(1),
        }
    }

    /// Starts `work` on a thread of its own once a worker is free.
    pub fn start(
        &self,
        kind: &'static str,
        title: String,
        work: impl FnOnce(&Job) -> Outcome + Send + 'static,
    ) -> Arc<Job> {
        let id = self.next.fetch_add(1, Ordering::Relaxed);
        let job = Arc::new(Job {
            id,
            kind,
            title,
            started: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
            cancel: AtomicBool::new(false),
            state: Mutex::new(State {
                status: Status::Queued,
                events: Vec::new(),
                report: String::new(),
            }),
            changed: watch::channel(0).0,
        });
        self.jobs
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .insert(id, job.clone());
        let (running, workers) = (self.running.clone(), self.workers);
        let worker = job.clone();
        std::thread::spawn(move || {
            {
                let (count, free) = &*running;
                let mut n = count.lock().unwrap_or_else(|e| e.into_inner());
                while *n >= workers {
                    n = free.wait(n).unwrap_or_else(|e| e.into_inner());
                }
                *n += 1;
            }
            worker.set(Status::Running, None);
            // A panic in the work is a bug, but it fails this job, not the server.
            let outcome =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| work(&worker)))
                    .unwrap_or_else(|_| {
                        (
                        Err("the job stopped on an internal error (a bug): see the server's log"
                            .into()),
                        String::new(),
                    )
                    });
            let (result, report) = outcome;
            worker.set(
                match result {
                    Ok(result) => Status::Done { result },
                    Err(message) => Status::Failed { message },
                },
                Some(report),
            );
            let (count, free) = &*running;
            *count.lock().unwrap_or_else(|e| e.into_inner()) -= 1;
            free.notify_one();
        });
        job
    }

    pub fn get(&self, id: u64) -> Option<Arc<Job>> {
        self.jobs
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .get(&id)
            .cloned()
    }

    pub fn all(&self) -> Vec<Arc<Job>> {
        self.jobs
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .values()
            .cloned()
            .collect()
    }
}
