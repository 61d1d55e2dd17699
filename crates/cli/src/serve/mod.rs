//! `mmgrasp serve`: grasps over HTTP (axum). The models load once and are shared; each request's
//! inference runs on the blocking pool, at most `max_concurrent` at a time, so `/health` and the
//! viewer answer while the network works; a request waits at most `queue_timeout` for its turn,
//! then gets 503. Bodies are bounded (`max_body_bytes`, 413 above). Every failure is JSON
//! `{"error": kind, "message": ...}` with a 4xx status naming the bad part, or 5xx for ours.
//!
//! | route | what |
//! |---|---|
//! | `GET /health` | liveness, the model, the limits |
//! | `GET /openapi.json` | the OpenAPI 3 description |
//! | `POST /v1/grasps` | multipart (`cloud` or `depth` + `camera` [+ `rgb`, `mask`], `instruction`, `options`) or JSON |
//! | `GET /v1/sample` | the built-in sample frame's grasps (what the viewer shows first) |
//! | `GET /` | the viewer |

pub mod request;
mod viewer;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use axum::extract::{DefaultBodyLimit, FromRequest, Multipart, Request, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use base64::Engine;
use serde::Serialize;
use tokio::sync::Semaphore;

use crate::report::GraspReport;
use crate::service::{PredictRequest, Prediction, Predictor, ServiceError};
use mmgrasp_sensor::ErrorKind;

/// Default request body limit, bytes: a 1280x720 depth + RGB pair is ~3 MB as PNG; a 1 M-point
/// binary cloud 16 MB.
pub const DEFAULT_MAX_BODY_BYTES: usize = 64 << 20;
/// Points of the cloud returned to viewers, at most (every n-th point).
pub const MAX_RETURNED_POINTS: usize = 60_000;
/// Default wait for a free inference slot.
pub const DEFAULT_QUEUE_TIMEOUT: Duration = Duration::from_secs(30);

/// The server's settings.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Where to listen.
    pub addr: SocketAddr,
    /// Largest request body, bytes.
    pub max_body_bytes: usize,
    /// Inferences at once (each uses the rayon pool: one or two per core pair is enough).
    pub max_concurrent: usize,
    /// Longest wait for a slot before 503.
    pub queue_timeout: Duration,
}

impl Default for ServerConfig {
    fn default() -> Self {
        Self {
            addr: SocketAddr::from(([127, 0, 0, 1], 8080)),
            max_body_bytes: DEFAULT_MAX_BODY_BYTES,
            max_concurrent: 2,
            queue_timeout: DEFAULT_QUEUE_TIMEOUT,
        }
    }
}

/// What the handlers share.
pub struct AppState {
    predictor: Predictor,
    slots: Semaphore,
    config: ServerConfig,
}

/// An error answer.
#[derive(Debug, Serialize)]
struct ErrorBody {
    error: &'static str,
    message: String,
}

/// A failed request: its status and reason.
#[derive(Debug)]
pub struct ApiError(StatusCode, &'static str, String);

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        (
            self.0,
            Json(ErrorBody {
                error: self.1,
                message: self.2,
            }),
        )
            .into_response()
    }
}

impl From<ServiceError> for ApiError {
    fn from(e: ServiceError) -> Self {
        let m = e.to_string();
        match &e {
            ServiceError::Input(s) => match s.kind {
                ErrorKind::Format | ErrorKind::Io | ErrorKind::NotFound => {
                    ApiError(StatusCode::BAD_REQUEST, "bad_format", m)
                }
                ErrorKind::Invalid => {
                    ApiError(StatusCode::UNPROCESSABLE_ENTITY, "invalid_input", m)
                }
                ErrorKind::TooLarge => ApiError(StatusCode::PAYLOAD_TOO_LARGE, "too_large", m),
            },
            ServiceError::Unavailable(_) => {
                ApiError(StatusCode::SERVICE_UNAVAILABLE, "unavailable", m)
            }
            ServiceError::Internal(_) => ApiError(StatusCode::INTERNAL_SERVER_ERROR, "internal", m),
        }
    }
}

impl From<mmgrasp_sensor::SensorError> for ApiError {
    fn from(e: mmgrasp_sensor::SensorError) -> Self {
        ServiceError::Input(e).into()
    }
}

/// The cloud returned to a viewer.
#[derive(Debug, Serialize, serde::Deserialize)]
pub struct CloudOut {
    /// Every n-th point, camera frame, m (f32 is plenty for display).
    pub points: Vec<[f32; 3]>,
    /// Their colours, when known.
    pub colors: Option<Vec<[u8; 3]>>,
}

/// The answer of `POST /v1/grasps`.
#[derive(Debug, Serialize, serde::Deserialize)]
pub struct GraspResponse {
    /// The report.
    #[serde(flatten)]
    pub report: GraspReport,
    /// With `include_cloud`: the cloud.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub cloud: Option<CloudOut>,
    /// With `include_picture`: the picture, PNG, base64.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub picture_png_base64: Option<String>,
    /// With `include_cloud`: the ranked grasps in the camera frame as GraspNet rows (for the
    /// viewer, which draws in the camera frame).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub camera_grasps: Option<Vec<[f64; 17]>>,
}

fn response(p: Prediction, include_cloud: bool, include_picture: bool) -> GraspResponse {
    let cloud = include_cloud.then(|| {
        let step = p.cloud.points.len().div_ceil(MAX_RETURNED_POINTS).max(1);
        CloudOut {
            points: p
                .cloud
                .points
                .iter()
                .step_by(step)
                .map(|q| [q.x as f32, q.y as f32, q.z as f32])
                .collect(),
            colors: p
                .cloud
                .colors
                .as_ref()
                .map(|c| c.iter().step_by(step).copied().collect()),
        }
    });
    let picture_png_base64 = include_picture.then(|| {
        base64::engine::general_purpose::STANDARD
            .encode(mmgrasp_data::image::rgb_png_bytes(&p.picture()))
    });
    let camera_grasps =
        include_cloud.then(|| p.camera_grasps.grasps.iter().map(|g| g.to_row()).collect());
    GraspResponse {
        report: p.report,
        cloud,
        picture_png_base64,
        camera_grasps,
    }
}

impl AppState {
    /// Loads the models.
    pub fn new(predictor: Predictor, config: ServerConfig) -> Self {
        Self {
            slots: Semaphore::new(config.max_concurrent.max(1)),
            predictor,
            config,
        }
    }

    /// Runs a prediction on the blocking pool once a slot is free.
    async fn run(self: Arc<Self>, req: PredictRequest) -> Result<Prediction, ApiError> {
        let permit = tokio::time::timeout(self.config.queue_timeout, self.slots.acquire())
            .await
            .map_err(|_| {
                ApiError(
                    StatusCode::SERVICE_UNAVAILABLE,
                    "busy",
                    format!(
                        "all {} inference slots stayed busy for {:?}; retry later",
                        self.config.max_concurrent, self.config.queue_timeout
                    ),
                )
            })?
            .map_err(|_| {
                ApiError(
                    StatusCode::SERVICE_UNAVAILABLE,
                    "shutting_down",
                    "the server is stopping".into(),
                )
            })?;
        let state = self.clone();
        let out = tokio::task::spawn_blocking(move || state.predictor.predict(&req))
            .await
            .map_err(|e| {
                ApiError(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "internal",
                    format!("inference panicked: {e}"),
                )
            })?;
        drop(permit);
        Ok(out?)
    }
}

async fn health(State(s): State<Arc<AppState>>) -> Json<serde_json::Value> {
    Json(serde_json::json!({
        "status": "ok",
        "version": env!("CARGO_PKG_VERSION"),
        "model": s.predictor.source(),
        "max_body_bytes": s.config.max_body_bytes,
        "max_concurrent": s.config.max_concurrent,
        "free_slots": s.slots.available_permits(),
        "viewer": viewer::available(),
        "instructions": s.predictor.instruction_models(),
    }))
}

async fn openapi() -> Response {
    ([(header::CONTENT_TYPE, "application/json")], OPENAPI).into_response()
}

/// The OpenAPI description served at `/openapi.json`.
pub const OPENAPI: &str = include_str!("openapi.json");

async fn grasps(
    State(s): State<Arc<AppState>>,
    req: Request,
) -> Result<Json<GraspResponse>, ApiError> {
    let content_type = req
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default()
        .to_string();
    let (request, options) = if content_type.starts_with("multipart/form-data") {
        let mut form = Multipart::from_request(req, &s).await.map_err(|e| {
            ApiError(
                StatusCode::BAD_REQUEST,
                "bad_format",
                format!("body: {}", e.body_text()),
            )
        })?;
        let mut parts = request::Parts::default();
        loop {
            let field = form.next_field().await.map_err(|e| multipart_error(&e))?;
            let Some(field) = field else { break };
            let name = field.name().unwrap_or_default().to_string();
            let bytes = field.bytes().await.map_err(|e| multipart_error(&e))?;
            parts.put(&name, bytes.to_vec())?;
        }
        request::from_parts(&parts)?
    } else if content_type.starts_with("application/json") {
        let Json(body) = Json::<request::JsonBody>::from_request(req, &s)
            .await
            .map_err(|e| {
                // Syntax and shape errors alike are a malformed body (axum says 422 for shapes).
                let (status, kind) = match e.status() {
                    StatusCode::PAYLOAD_TOO_LARGE => (StatusCode::PAYLOAD_TOO_LARGE, "too_large"),
                    _ => (StatusCode::BAD_REQUEST, "bad_format"),
                };
                ApiError(status, kind, format!("body: {}", e.body_text()))
            })?;
        request::from_json(body)?
    } else {
        return Err(ApiError(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            format!("Content-Type {content_type:?}: send multipart/form-data or application/json (see /openapi.json)"),
        ));
    };
    let (cloud, picture) = (options.include_cloud, options.include_picture);
    let p = s.run(request).await?;
    Ok(Json(response(p, cloud, picture)))
}

fn multipart_error(e: &axum::extract::multipart::MultipartError) -> ApiError {
    // A body cut short (a lying Content-Length) is the client's fault whatever axum's status says.
    let (status, kind) = if e.status() == StatusCode::PAYLOAD_TOO_LARGE {
        (StatusCode::PAYLOAD_TOO_LARGE, "too_large")
    } else {
        (StatusCode::BAD_REQUEST, "bad_format")
    };
    ApiError(status, kind, format!("body: {}", e.body_text()))
}

async fn sample(State(s): State<Arc<AppState>>) -> Result<Json<GraspResponse>, ApiError> {
    let req = viewer::sample_request()?;
    let p = s.run(req).await?;
    Ok(Json(response(p, true, true)))
}

async fn not_found(req: Request) -> ApiError {
    ApiError(
        StatusCode::NOT_FOUND,
        "not_found",
        format!(
            "no route {} {} (see /openapi.json)",
            req.method(),
            req.uri().path()
        ),
    )
}

async fn method_not_allowed(req: Request) -> ApiError {
    ApiError(
        StatusCode::METHOD_NOT_ALLOWED,
        "method_not_allowed",
        format!(
            "{} {}: /v1/grasps takes POST, the other routes GET (see /openapi.json)",
            req.method(),
            req.uri().path()
        ),
    )
}

/// The routes over `state`.
pub fn router(state: Arc<AppState>) -> Router {
    let limit = state.config.max_body_bytes;
    Router::new()
        .route("/health", get(health))
        .route("/openapi.json", get(openapi))
        .route("/v1/grasps", post(grasps))
        .route("/v1/sample", get(sample))
        .merge(viewer::routes())
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(limit))
        .with_state(state)
}

/// A server started on its own runtime thread, for tests and benchmarks.
pub struct Running {
    /// The bound address.
    pub addr: SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// Starts a server in the background (port 0 picks a free one) and returns once it listens.
pub fn spawn(predictor: Predictor, config: ServerConfig) -> anyhow::Result<Running> {
    let listener = std::net::TcpListener::bind(config.addr)?;
    listener.set_nonblocking(true)?;
    let addr = listener.local_addr()?;
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let state = Arc::new(AppState::new(predictor, config));
    let thread = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .expect("tokio runtime");
        rt.block_on(async move {
            let listener = tokio::net::TcpListener::from_std(listener).expect("listener");
            let _ = axum::serve(listener, router(state))
                .with_graceful_shutdown(async {
                    let _ = rx.await;
                })
                .await;
        });
    });
    Ok(Running {
        addr,
        stop: Some(tx),
        thread: Some(thread),
    })
}

/// `mmgrasp serve`: runs until Ctrl-C.
pub fn serve(predictor: Predictor, config: ServerConfig) -> anyhow::Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(config.addr).await?;
        println!(
            "mmgrasp serve: http://{} (viewer at /, API at /v1/grasps, description at /openapi.json); Ctrl-C stops",
            listener.local_addr()?
        );
        let state = Arc::new(AppState::new(predictor, config));
        axum::serve(listener, router(state))
            .with_graceful_shutdown(async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await?;
        Ok(())
    })
}
