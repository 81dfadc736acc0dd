//! `gimbal-sysid serve`: the web workbench, a local server over the same code the commands
//! run. The page (plain HTML, CSS and JavaScript modules, uPlot for the plots) is embedded
//! in the binary; the API is JSON under `/api`, training progress streams as server-sent
//! events.
//!
//! Security: it listens on loopback unless told otherwise, and then every API request needs
//! the token (generated and printed if not given). The Host header must name the server (no
//! DNS rebinding), a state-changing request from a browser must come from the page's own
//! origin, uploads have a size limit, and files are named, never given as paths
//! ([`workspace`]).

mod api;
mod assets;
mod jobs;
mod workspace;

use anyhow::{bail, Context, Result};
use axum::extract::{Request, State};
use axum::http::{header, Method, StatusCode};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use clap::Args;
use serde_json::json;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Args, Debug)]
pub struct ServeArgs {
    /// Address to listen on; port 0 picks a free one. Off loopback every API request needs
    /// the token.
    #[arg(long, default_value = "127.0.0.1:8080", value_name = "ADDR")]
    pub listen: String,
    /// Write the port listened on to this file (for scripts and tests with port 0).
    #[arg(long, value_name = "FILE")]
    pub port_file: Option<PathBuf>,
    /// The folder of the workbench's data and models (created if missing).
    #[arg(long, default_value = "workbench", value_name = "DIR")]
    pub workspace: PathBuf,
    /// The API token; required off loopback, generated and printed when not given there.
    #[arg(long, value_name = "TOKEN")]
    pub token: Option<String>,
    /// Largest upload (MB).
    #[arg(long, default_value_t = 200, value_name = "MB")]
    pub max_upload_mb: u64,
    /// Jobs run at once; more wait their turn.
    #[arg(long, default_value_t = 2, value_name = "N")]
    pub workers: usize,
}

/// What every handler shares.
pub struct App {
    pub workspace: workspace::Workspace,
    pub jobs: jobs::Jobs,
    pub token: Option<String>,
    pub max_upload: usize,
    /// The host names the Host header may carry (with the port).
    hosts: Vec<String>,
}

pub type Shared = Arc<App>;

/// An API error: a status and a message for the page.
#[derive(Debug)]
pub struct ApiError {
    status: StatusCode,
    message: String,
}

impl ApiError {
    pub fn bad(message: impl Into<String>) -> Self {
        ApiError {
            status: StatusCode::BAD_REQUEST,
            message: message.into(),
        }
    }
    pub fn not_found(message: impl Into<String>) -> Self {
        ApiError {
            status: StatusCode::NOT_FOUND,
            message: message.into(),
        }
    }
    pub fn internal(e: impl std::fmt::Display) -> Self {
        ApiError {
            status: StatusCode::INTERNAL_SERVER_ERROR,
            message: e.to_string(),
        }
    }
    fn status(status: StatusCode, message: impl Into<String>) -> Self {
        ApiError {
            status,
            message: message.into(),
        }
    }
}

/// A library error, as the command line words it.
impl From<anyhow::Error> for ApiError {
    fn from(e: anyhow::Error) -> Self {
        ApiError::bad(crate::message(&e))
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (self.status, axum::Json(json!({ "error": self.message }))).into_response()
    }
}

/// A token of 128 random bits, hex, from the operating system's entropy (through the
/// std hasher's random keys, which need no extra crate).
fn fresh_token() -> String {
    use std::hash::{BuildHasher, RandomState};
    (0..2)
        .map(|i| format!("{:016x}", RandomState::new().hash_one(i)))
        .collect()
}

/// The token the server at `addr` asks for: the one given (16 characters at least), else
/// none on loopback and a fresh one off it.
fn token_for(addr: SocketAddr, given: Option<&str>) -> Result<Option<String>> {
    Ok(match given {
        Some(t) if t.len() < 16 => bail!("--token: at least 16 characters"),
        Some(t) => Some(t.to_string()),
        None if addr.ip().is_loopback() => None,
        None => Some(fresh_token()),
    })
}

pub fn run(a: &ServeArgs) -> Result<()> {
    let addr: SocketAddr = a.listen.parse().with_context(|| {
        format!(
            "--listen {}: expected IP:PORT, e.g. 127.0.0.1:8080",
            a.listen
        )
    })?;
    anyhow::ensure!(
        (1..=64).contains(&a.workers),
        "--workers {}: must be between 1 and 64",
        a.workers
    );
    anyhow::ensure!(
        (1..=100_000).contains(&a.max_upload_mb),
        "--max-upload-mb {}: must be between 1 and 100000",
        a.max_upload_mb
    );
    let token = token_for(addr, a.token.as_deref())?;
    let workspace = workspace::Workspace::open(&a.workspace)
        .with_context(|| format!("--workspace {}", a.workspace.display()))?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .with_context(|| format!("--listen {addr}"))?;
        let bound = listener.local_addr()?;
        let hosts = host_names(bound);
        let app = Arc::new(App {
            workspace,
            jobs: jobs::Jobs::new(a.workers),
            token: token.clone(),
            max_upload: (a.max_upload_mb * 1_000_000) as usize,
            hosts,
        });
        if let Some(f) = &a.port_file {
            sysid_io::atomic_write(f, |w| write!(w, "{}", bound.port()))?;
        }
        let url = match &token {
            Some(t) => format!("http://{bound}/?token={t}"),
            None => format!("http://{bound}/"),
        };
        eprintln!(
            "workbench on {url} (workspace {})",
            app.workspace.root().display()
        );
        axum::serve(listener, router(app)).await?;
        Ok(())
    })
}

/// The Host header values that name this server: its address, and `localhost` on loopback.
fn host_names(bound: SocketAddr) -> Vec<String> {
    let port = bound.port();
    let mut hosts = vec![bound.to_string()];
    if bound.ip().is_loopback() {
        hosts.extend([
            format!("localhost:{port}"),
            format!("127.0.0.1:{port}"),
            format!("[::1]:{port}"),
        ]);
    }
    hosts
}

pub fn router(app: Shared) -> axum::Router {
    api::routes(app.clone())
        .merge(assets::routes())
        .layer(axum::middleware::from_fn_with_state(app.clone(), guard))
        .with_state(app)
}

/// The security rules every request passes: Host, origin, token.
async fn guard(State(app): State<Shared>, request: Request, next: Next) -> Response {
    let headers = request.headers();
    let host = headers
        .get(header::HOST)
        .and_then(|h| h.to_str().ok())
        .unwrap_or("");
    if !app.hosts.iter().any(|h| h == host) {
        return ApiError::status(
            StatusCode::MISDIRECTED_REQUEST,
            format!("host `{host}` is not this server"),
        )
        .into_response();
    }
    let changes = !matches!(*request.method(), Method::GET | Method::HEAD);
    if changes {
        let origin = headers.get(header::ORIGIN).and_then(|o| o.to_str().ok());
        let site = headers.get("sec-fetch-site").and_then(|o| o.to_str().ok());
        let foreign = origin.is_some_and(|o| o != format!("http://{host}"))
            || site.is_some_and(|s| s == "cross-site" || s == "same-site");
        if foreign {
            return ApiError::status(
                StatusCode::FORBIDDEN,
                "a state-changing request from another origin is refused",
            )
            .into_response();
        }
    }
    let api = request.uri().path().starts_with("/api/");
    if let (true, Some(token)) = (api, &app.token) {
        let bearer = headers
            .get(header::AUTHORIZATION)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.strip_prefix("Bearer "));
        // EventSource cannot send headers: the streams take it in the query.
        let query = request.uri().query().and_then(|q| {
            q.split('&')
                .find_map(|kv| kv.strip_prefix("token="))
                .map(str::to_string)
        });
        let given = bearer.map(str::to_string).or(query);
        if given.as_deref() != Some(token.as_str()) {
            return ApiError::status(StatusCode::UNAUTHORIZED, "this server needs its token")
                .into_response();
        }
    }
    next.run(request).await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_loopback_a_token_is_required_and_made_when_not_given() {
        let on = "127.0.0.1:8080".parse().unwrap();
        let off = "0.0.0.0:8080".parse().unwrap();
        assert_eq!(token_for(on, None).unwrap(), None);
        let made = token_for(off, None).unwrap().unwrap();
        assert_eq!(made.len(), 32);
        assert!(made.chars().all(|c| c.is_ascii_hexdigit()));
        assert_ne!(
            token_for(off, None).unwrap().unwrap(),
            made,
            "fresh each time"
        );
        let given = "0123456789abcdefXYZ";
        assert_eq!(token_for(off, Some(given)).unwrap().as_deref(), Some(given));
        assert!(token_for(on, Some("short")).is_err());
    }
}
