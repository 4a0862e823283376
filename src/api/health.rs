//! Probes and build facts: `GET /healthz` (the process answers), `GET /readyz` (the store answers),
//! `GET /v1/version`, and the API's own description: `GET /openapi.json` and a browsable `GET /docs`.

use axum::extract::State;
use axum::routing::get;
use axum::{Json, Router};
use serde::Serialize;
use serde_json::{json, Value};

use super::error::ApiError;
use super::state::AppState;
use crate::build_info;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/healthz", get(healthz))
        .route("/readyz", get(readyz))
        .route("/v1/version", get(version))
        .route("/openapi.json", get(openapi))
        .route("/docs", get(docs))
}

/// The OpenAPI document of this server, embedded at build time from `openapi/openapi.json`.
pub const OPENAPI: &str = include_str!("../../openapi/openapi.json");

async fn openapi() -> impl axum::response::IntoResponse {
    (
        [(axum::http::header::CONTENT_TYPE, "application/json")],
        OPENAPI,
    )
}

async fn docs() -> axum::response::Html<&'static str> {
    axum::response::Html(include_str!("docs.html"))
}

async fn healthz() -> Json<Value> {
    Json(json!({"status": "ok"}))
}

async fn readyz(State(state): State<AppState>) -> Result<Json<Value>, ApiError> {
    state
        .store
        .ping()
        .await
        .map_err(|e| ApiError::NotReady(format!("store is not reachable: {e}")))?;
    Ok(Json(
        json!({"status": "ready", "store": state.store.engine()}),
    ))
}

#[derive(Debug, Serialize)]
pub struct VersionInfo {
    pub seakeep: &'static str,
    pub git_revision: &'static str,
    pub libtorch: &'static str,
    /// libtorch intra-op threads each worker and prediction uses.
    pub threads: usize,
    pub workers: usize,
    pub uptime_s: f64,
}

async fn version(State(state): State<AppState>) -> Json<VersionInfo> {
    Json(VersionInfo {
        seakeep: build_info::VERSION,
        git_revision: build_info::GIT_REVISION,
        libtorch: build_info::LIBTORCH_VERSION,
        threads: state.config.torch_threads(),
        workers: state.config.workers,
        uptime_s: state.started.elapsed().as_secs_f64(),
    })
}
