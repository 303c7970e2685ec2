//! `cartpole serve`: a local web app that plays the project's exact tasks with its models at
//! their real rate, takes pushes, physics changes and observation noise from the page, and
//! trains new policies from the page.
//!
//! One page (embedded in the binary; nothing comes from the internet) talks to the server over
//! plain HTTP with JSON for listing tasks, models and runs and for starting a run, and over a
//! WebSocket per open page for its episode: commands up ([`play::Command`]), a frame per step
//! down ([`play::Message`]). Each page's episode steps on a thread of its own. Models and runs
//! are named by id, never by a path.

pub mod catalog;
pub mod guard;
pub mod play;
pub mod runs;

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use axum::Json;
use axum::extract::ws::{Message as WsMessage, WebSocket, WebSocketUpgrade};
use axum::extract::{Path as UrlPath, State};
use axum::http::{StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use serde_json::json;

use axum::extract::rejection::BytesRejection;
use catalog::Catalog;
use runs::{Runs, StartRequest};

use crate::tasks::Task;

/// The page, with its script and styles.
const PAGE: &str = include_str!("page.html");

/// What the server runs with.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    pub bind: SocketAddr,
    /// Model files added to the shipped ones.
    pub models: Vec<std::path::PathBuf>,
    /// Where runs started from a page go, and where other processes' runs are watched.
    pub runs: std::path::PathBuf,
    /// Open pages at most.
    pub max_pages: usize,
    /// Runs training at once at most.
    pub max_runs: usize,
    /// A DQN or on-policy run's environment steps at most.
    pub max_budget: u64,
    /// A SAC or TD3 run's environment steps at most.
    pub max_off_policy_budget: u64,
}

struct App {
    catalog: Catalog,
    runs: Arc<Runs>,
    pages: AtomicUsize,
    max_pages: usize,
}

type Shared = State<Arc<App>>;

fn error(status: StatusCode, message: impl Into<String>) -> Response {
    (status, Json(json!({ "error": message.into() }))).into_response()
}

/// The tasks: name, reference, observations, actions, parameters, rate, what a push is and the
/// parameters the page offers sliders for.
fn tasks() -> serde_json::Value {
    let list: Vec<serde_json::Value> = Task::all_defaults()
        .iter()
        .map(|t| {
            json!({
                "name": t.name(),
                "reference": t.reference(),
                "observations": t.obs_names(),
                "actions": t.action_names(),
                "parameters": t,
                "steps_per_second": 1.0 / t.seconds_per_step(),
                "push": t.push(),
                "tunable": t.tunable(),
            })
        })
        .collect();
    json!(list)
}

async fn page() -> impl IntoResponse {
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        Html(PAGE),
    )
}

async fn list_tasks() -> Json<serde_json::Value> {
    Json(tasks())
}

async fn list_models(State(app): Shared) -> Json<serde_json::Value> {
    Json(json!(app.catalog.models()))
}

async fn list_runs(State(app): Shared) -> Json<serde_json::Value> {
    let runs = app.runs.clone();
    let list = tokio::task::spawn_blocking(move || runs.list())
        .await
        .unwrap_or_default();
    Json(json!(list))
}

/// A request body's size at most.
pub const MAX_BODY: usize = 16 * 1024;

/// A page's WebSocket commands in any one second at most; more are refused.
pub const MAX_COMMANDS_PER_SECOND: usize = 100;

fn refusal(refused: runs::Refused) -> Response {
    error(
        StatusCode::from_u16(refused.status).unwrap_or(StatusCode::BAD_REQUEST),
        refused.message,
    )
}

async fn start_run(
    State(app): Shared,
    body: Result<axum::body::Bytes, BytesRejection>,
) -> Response {
    let body = match body {
        Ok(body) => body,
        Err(e) => {
            return error(
                e.status(),
                format!(
                    "{}; a run request is at most {MAX_BODY} bytes",
                    e.body_text()
                ),
            );
        }
    };
    let request = match StartRequest::parse(&body) {
        Ok(r) => r,
        Err(refused) => return error(StatusCode::BAD_REQUEST, refused.to_string()),
    };
    let runs = app.runs.clone();
    match tokio::task::spawn_blocking(move || runs.start(request)).await {
        Ok(Ok(id)) => (StatusCode::CREATED, Json(json!({ "id": id }))).into_response(),
        Ok(Err(refused)) => refusal(refused),
        Err(e) => error(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
    }
}

async fn stop_run(State(app): Shared, UrlPath(id): UrlPath<String>) -> Response {
    match app.runs.stop_run(&id) {
        Ok(()) => (
            StatusCode::ACCEPTED,
            Json(json!({ "id": id, "status": "stopping" })),
        )
            .into_response(),
        Err(refused) => refusal(refused),
    }
}

async fn run_curve(State(app): Shared, UrlPath(id): UrlPath<String>) -> Response {
    let runs = app.runs.clone();
    let lookup = id.clone();
    let found = tokio::task::spawn_blocking(move || {
        let info = runs.list().into_iter().find(|r| r.id == lookup)?;
        Some((info, runs.curve(&lookup)))
    })
    .await
    .ok()
    .flatten();
    match found {
        Some((info, curve)) => Json(json!({ "run": info, "curve": curve })).into_response(),
        None => error(
            StatusCode::NOT_FOUND,
            format!("no run '{id}'; GET /api/runs lists them"),
        ),
    }
}

async fn not_found() -> Response {
    error(
        StatusCode::NOT_FOUND,
        "nothing here; the app is at /, its API under /api/ (tasks, models, runs) and /ws",
    )
}

async fn socket(State(app): Shared, upgrade: WebSocketUpgrade) -> Response {
    let open = app.pages.fetch_add(1, Ordering::SeqCst);
    if open >= app.max_pages {
        app.pages.fetch_sub(1, Ordering::SeqCst);
        return error(
            StatusCode::SERVICE_UNAVAILABLE,
            format!(
                "{} pages are open, the most at once (serve --max-pages raises the cap)",
                app.max_pages
            ),
        );
    }
    upgrade
        .max_message_size(MAX_BODY)
        .on_upgrade(move |ws| async move {
            page_socket(app.clone(), ws).await;
            app.pages.fetch_sub(1, Ordering::SeqCst);
        })
}

/// The times of a page's last commands taken: one more within a second of the oldest of a full
/// window is refused.
#[derive(Debug, Default)]
struct CommandRate {
    taken: std::collections::VecDeque<std::time::Instant>,
}

impl CommandRate {
    /// Whether a command arriving at `now` is taken (and counted).
    fn admit(&mut self, now: std::time::Instant) -> bool {
        if self.taken.len() == MAX_COMMANDS_PER_SECOND {
            let oldest = self.taken[0];
            if now.duration_since(oldest) < std::time::Duration::from_secs(1) {
                return false;
            }
            self.taken.pop_front();
        }
        self.taken.push_back(now);
        true
    }
}

/// One open page: its commands go to its episode's thread, the thread's messages to the page.
async fn page_socket(app: Arc<App>, mut ws: WebSocket) {
    let (commands, inbox) = std::sync::mpsc::channel::<play::Command>();
    // About a second of frames in flight at most: a page that cannot keep up slows its own
    // episode (the thread waits for room), so it misses no step and the server's memory stays
    // bounded.
    let (frames, mut outbox) = tokio::sync::mpsc::channel::<String>(64);
    let catalog_app = app.clone();
    let mut rate = CommandRate::default();
    let player = std::thread::spawn(move || {
        play::run(&catalog_app.catalog, inbox, &mut |message| {
            let text = serde_json::to_string(&message).expect("messages serialise");
            frames.blocking_send(text).is_ok()
        });
    });
    loop {
        tokio::select! {
            incoming = ws.recv() => {
                let Some(Ok(message)) = incoming else { break };
                let text = match message {
                    WsMessage::Text(t) => t.to_string(),
                    WsMessage::Close(_) => break,
                    _ => continue,
                };
                let refused = if !rate.admit(std::time::Instant::now()) {
                    Some(play::CommandError::TooFast(MAX_COMMANDS_PER_SECOND))
                } else {
                    match play::parse(&text) {
                        Ok(command) => {
                            if commands.send(command).is_err() {
                                break;
                            }
                            None
                        }
                        Err(refused) => Some(refused),
                    }
                };
                if let Some(refused) = refused {
                    let reply = json!({ "kind": "error", "message": refused.to_string() });
                    if ws.send(WsMessage::Text(reply.to_string().into())).await.is_err() {
                        break;
                    }
                }
            }
            outgoing = outbox.recv() => {
                let Some(text) = outgoing else { break };
                if ws.send(WsMessage::Text(text.into())).await.is_err() {
                    break;
                }
            }
        }
    }
    drop(commands);
    drop(outbox);
    let _ = tokio::task::spawn_blocking(move || player.join()).await;
}

/// Whether `addr` can be reached only from this machine.
pub fn is_loopback(addr: &SocketAddr) -> bool {
    addr.ip().is_loopback()
}

/// Serves until Ctrl-C; `ready` gets the address bound (the port chosen for port 0). Runs
/// training from pages are stopped cleanly, each leaving a resumable `last/`, before it returns.
pub fn serve(options: ServeOptions, ready: &mut dyn FnMut(SocketAddr)) -> anyhow::Result<()> {
    let runs = Arc::new(Runs::new(
        options.runs.clone(),
        options.max_runs,
        options.max_budget,
        options.max_off_policy_budget,
    ));
    let catalog = Catalog::new(&options.models, runs.clone())?;
    let app = Arc::new(App {
        catalog,
        runs: runs.clone(),
        pages: AtomicUsize::new(0),
        max_pages: options.max_pages,
    });
    let router = axum::Router::new()
        .route("/", get(page))
        .route("/api/tasks", get(list_tasks))
        .route("/api/models", get(list_models))
        .route("/api/runs", get(list_runs).post(start_run))
        .route("/api/runs/{id}", get(run_curve))
        .route("/api/runs/{id}/stop", post(stop_run))
        .route("/ws", get(socket))
        .fallback(not_found)
        .layer(axum::extract::DefaultBodyLimit::max(MAX_BODY))
        .with_state(app);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let listener = tokio::net::TcpListener::bind(options.bind)
            .await
            .map_err(|e| {
                anyhow::anyhow!(
                    "cannot listen on {}: {e}; choose another --bind address or port",
                    options.bind
                )
            })?;
        let bound = listener.local_addr()?;
        ready(bound);
        let router = router.layer(axum::middleware::from_fn_with_state(
            guard::Guard::new(bound),
            guard::check,
        ));
        axum::serve(listener, router)
            .with_graceful_shutdown(async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await?;
        anyhow::Ok(())
    })?;
    // Open pages' sockets close with the runtime; their episode threads end on their own.
    runtime.shutdown_timeout(std::time::Duration::from_secs(2));
    runs.shutdown();
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn a_page_gets_100_commands_in_any_second() {
        let mut rate = CommandRate::default();
        let t0 = Instant::now();
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        for i in 0..MAX_COMMANDS_PER_SECOND as u64 {
            assert!(rate.admit(at(i)), "command {i}");
        }
        assert!(!rate.admit(at(500)), "the 101st within the second");
        assert!(!rate.admit(at(999)));
        // A second after the first, one place is free; refused commands took none.
        assert!(rate.admit(at(1000)));
        assert!(!rate.admit(at(1000)));
        assert!(rate.admit(at(1001)));
    }
}
