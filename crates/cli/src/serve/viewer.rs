//! The viewer page and its assets, and the built-in sample frame it shows first.

use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use std::sync::Arc;

use mmgrasp_sensor::rgbd::decode_images;

use super::AppState;
use crate::service::{PredictRequest, Scene};

const INDEX: &str = include_str!("../../../../web/index.html");
const APP: &str = include_str!("../../../../web/app.js");
/// three.js as npm installed it (empty when it was not installed at build time).
const THREE: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/three.module.min.js"));

/// The sample frame: the simulation's front camera (docs/sample).
pub const SAMPLE_DEPTH: &[u8] = include_bytes!("../../../../docs/sample/depth.png");
/// Its RGB image.
pub const SAMPLE_RGB: &[u8] = include_bytes!("../../../../docs/sample/rgb.png");
/// Its camera file.
pub const SAMPLE_CAMERA: &str = include_str!("../../../../docs/sample/camera.toml");

/// Whether three.js was vendored into this build.
pub fn available() -> bool {
    !THREE.is_empty()
}

/// The sample frame as a request (camera frame, the default gripper).
pub fn sample_request() -> Result<PredictRequest, mmgrasp_sensor::SensorError> {
    let camera = mmgrasp_sensor::camera::parse_camera("docs/sample/camera.toml", SAMPLE_CAMERA)?;
    let images = decode_images(SAMPLE_DEPTH, Some(SAMPLE_RGB), None)?;
    Ok(PredictRequest::new(Scene::Rgbd { images, camera }))
}

fn asset(content_type: &'static str, body: &'static [u8]) -> Response {
    (
        [
            (header::CONTENT_TYPE, content_type),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        body,
    )
        .into_response()
}

async fn three() -> Response {
    if available() {
        asset("text/javascript", THREE)
    } else {
        (
            StatusCode::SERVICE_UNAVAILABLE,
            "three.js was not vendored into this build: run `bash scripts/setup.sh` (npm install in web/), then rebuild",
        )
            .into_response()
    }
}

/// `/`, `/viewer/app.js`, `/viewer/three.module.min.js`.
pub fn routes() -> Router<Arc<AppState>> {
    Router::new()
        .route(
            "/",
            get(|| async { asset("text/html; charset=utf-8", INDEX.as_bytes()) }),
        )
        .route(
            "/viewer/app.js",
            get(|| async { asset("text/javascript", APP.as_bytes()) }),
        )
        .route("/viewer/three.module.min.js", get(three))
}
