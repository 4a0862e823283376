//! The HTTP layer: a thin axum adapter over the library. Each resource module exposes
//! `router() -> Router<AppState>`; they are merged here with the middleware every route shares
//! (request ids, tracing, body limit, JSON error bodies). Handlers parse, call one core function, map.

pub mod auth;
pub mod dashboard;
pub mod datasets;
pub mod error;
pub mod extract;
pub mod health;
pub mod jobs;
pub mod models;
pub mod oip;
pub mod openapi;
pub mod pagination;
pub mod platform_stream;
pub mod platforms;
pub mod predict;
pub mod runs;
pub mod state;
pub mod studies;
pub mod telemetry;

use axum::extract::{DefaultBodyLimit, Request};
use axum::http::{header, HeaderName};
use axum::middleware::{self, Next};
use axum::response::Response;
use axum::Router;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::TraceLayer;

use error::{error_body, ApiError};
pub use state::AppState;

const REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// Every route of the API, with shared middleware, over `state`.
pub fn router(state: AppState) -> Router {
    let body_limit = state.config.max_json_bytes;
    Router::new()
        .merge(health::router())
        .merge(dashboard::router())
        .merge(datasets::router())
        .merge(jobs::router())
        .merge(runs::router())
        .merge(models::router())
        .merge(predict::router())
        .merge(oip::router())
        .merge(platforms::router())
        .merge(platform_stream::router())
        .merge(studies::router())
        .merge(telemetry::router())
        // On the routes, before the 405 fallback is installed: axum's route_layer wraps a route's
        // fallback too, so this order is what lets an unknown path (404) or a method no route has
        // (405, with Allow) answer the same with or without the token: neither names anything the
        // token guards, and every route is public in /openapi.json anyway.
        .route_layer(middleware::from_fn_with_state(
            state.clone(),
            auth::require_token,
        ))
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(body_limit))
        .route_layer(middleware::from_fn(telemetry::track))
        .layer(middleware::from_fn(json_error_bodies))
        .layer(PropagateRequestIdLayer::new(REQUEST_ID))
        .layer(TraceLayer::new_for_http())
        .layer(SetRequestIdLayer::new(REQUEST_ID, MakeRequestUuid))
        .with_state(state)
}

async fn not_found(request: Request) -> ApiError {
    ApiError::NotFound(format!(
        "no route for {} {}",
        request.method(),
        request.uri().path()
    ))
}

async fn method_not_allowed(request: Request) -> ApiError {
    ApiError::MethodNotAllowed {
        method: request.method().to_string(),
        path: request.uri().path().to_string(),
    }
}

/// Errors produced below our handlers (tower layers, axum's own rejections) come as plain text or with
/// no body; give them the API's JSON shape so a client parses one format for every failure.
async fn json_error_bodies(request: Request, next: Next) -> Response {
    let response = next.run(request).await;
    let status = response.status();
    if !(status.is_client_error() || status.is_server_error()) {
        return response;
    }
    let is_json = response
        .headers()
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/json"));
    if is_json {
        return response;
    }
    let (parts, body) = response.into_parts();
    let text = axum::body::to_bytes(body, 4096)
        .await
        .ok()
        .map(|b| String::from_utf8_lossy(&b).trim().to_string())
        .filter(|t| !t.is_empty())
        .unwrap_or_else(|| status.canonical_reason().unwrap_or("error").to_lowercase());
    let mut rewritten = error_body(status, &text);
    for (name, value) in parts.headers.iter() {
        if name != header::CONTENT_TYPE && name != header::CONTENT_LENGTH {
            rewritten.headers_mut().insert(name.clone(), value.clone());
        }
    }
    rewritten
}
