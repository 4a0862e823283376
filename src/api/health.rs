//! Probes and build facts: `GET /healthz` (the process answers), `GET /readyz` (the store answers),
//! `GET /v1/version`, and the API's own description: `GET /openapi.json` and a browsable `GET /docs`.

use axum::extract::State;
use axum::routing::get;
use axum::{Json, Router};
use serde::Serialize;
use utoipa::ToSchema;

use super::error::{ApiError, ErrorBody};
use super::state::AppState;
use crate::build_info;
use crate::store::Engine;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/healthz", get(healthz))
        .route("/readyz", get(readyz))
        .route("/v1/version", get(version))
        .route("/openapi.json", get(openapi))
        .route("/docs", get(docs))
}

/// This document
#[utoipa::path(get, path = "/openapi.json", operation_id = "openapi",
    responses((status = 200, description = "OpenAPI 3.1", body = Object, content_type = "application/json")))]
pub(super) async fn openapi() -> impl axum::response::IntoResponse {
    (
        [(axum::http::header::CONTENT_TYPE, "application/json")],
        super::openapi::document(),
    )
}

/// A browsable page of this document
#[utoipa::path(get, path = "/docs", operation_id = "docs",
    responses((status = 200, description = "HTML", body = String, content_type = "text/html")))]
pub(super) async fn docs() -> axum::response::Html<&'static str> {
    axum::response::Html(include_str!("docs.html"))
}

#[derive(Debug, Serialize, ToSchema)]
pub struct Status {
    pub status: &'static str,
    /// /readyz only: the engine holding the store (postgres when nodes share it)
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = engine_schema, required = false)]
    pub store: Option<Engine>,
}

fn engine_schema() -> utoipa::openapi::Object {
    let engines = [Engine::Sqlite, Engine::Postgres]
        .map(|e| serde_json::to_value(e).expect("an engine serialises"));
    super::openapi::string_enum(engines.iter().filter_map(|e| e.as_str()))
        .description(Some(
            "/readyz only: the engine holding the store (postgres when nodes share it)",
        ))
        .build()
}

/// The process answers
#[utoipa::path(get, path = "/healthz", operation_id = "healthz",
    responses((status = 200, description = "Alive", body = Status)))]
pub(super) async fn healthz() -> Json<Status> {
    Json(Status {
        status: "ok",
        store: None,
    })
}

/// Ok when the store answers, else the 503 of both readiness probes (`/readyz` and OIP's).
pub(super) async fn store_reachable(state: &AppState) -> Result<(), ApiError> {
    state
        .store
        .ping()
        .await
        .map_err(|e| ApiError::NotReady(format!("store is not reachable: {e}")))
}

/// The store answers (SQLite, or the shared Postgres: 503 while it cannot be reached)
#[utoipa::path(get, path = "/readyz", operation_id = "readyz",
    responses(
        (status = 200, description = "Ready", body = Status),
        (status = 503, description = "Store not reachable", body = ErrorBody),
    ))]
pub(super) async fn readyz(State(state): State<AppState>) -> Result<Json<Status>, ApiError> {
    store_reachable(&state).await?;
    Ok(Json(Status {
        status: "ready",
        store: Some(state.store.engine()),
    }))
}

#[derive(Debug, Serialize, ToSchema)]
#[schema(as = Version)]
pub struct VersionInfo {
    pub seakeep: &'static str,
    pub git_revision: &'static str,
    pub libtorch: &'static str,
    /// libtorch intra-op threads each worker and prediction uses.
    pub threads: usize,
    pub workers: usize,
    pub uptime_s: f64,
}

/// Build and runtime facts
#[utoipa::path(get, path = "/v1/version", operation_id = "version",
    responses((status = 200, description = "Version", body = VersionInfo)))]
pub(super) async fn version(State(state): State<AppState>) -> Json<VersionInfo> {
    Json(VersionInfo {
        seakeep: build_info::VERSION,
        git_revision: build_info::GIT_REVISION,
        libtorch: build_info::LIBTORCH_VERSION,
        threads: state.config.torch_threads(),
        workers: state.config.workers,
        uptime_s: state.started.elapsed().as_secs_f64(),
    })
}
