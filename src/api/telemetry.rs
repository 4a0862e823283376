//! Prometheus metrics at `GET /metrics`: HTTP requests and latencies by route template, queue depth and
//! jobs by state (read from the store at scrape time), training epoch time and prediction latency
//! (recorded by `jobs` and the predict handlers through the `metrics` facade).

use std::sync::OnceLock;
use std::time::Instant;

use axum::extract::{MatchedPath, Request, State};
use axum::http::header;
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use metrics_exporter_prometheus::{Matcher, PrometheusBuilder, PrometheusHandle};

use super::error::ApiError;
use super::state::AppState;
use crate::store::jobs::JobState;

/// Seconds; from sub-millisecond predictions to hour-long epochs.
const BUCKETS: &[f64] = &[
    0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
    60.0, 300.0, 1800.0,
];

/// The process-wide recorder (installed once; every server in the process reports through it).
pub fn handle() -> &'static PrometheusHandle {
    static HANDLE: OnceLock<PrometheusHandle> = OnceLock::new();
    HANDLE.get_or_init(|| {
        let builder = PrometheusBuilder::new()
            .set_buckets_for_metric(Matcher::Suffix("_seconds".into()), BUCKETS)
            .unwrap_or_else(|_| PrometheusBuilder::new());
        let recorder = builder.build_recorder();
        let handle = recorder.handle();
        // Another recorder may already be installed (an embedding program): ours still renders what it got.
        let _ = metrics::set_global_recorder(recorder);
        handle
    })
}

pub fn router() -> Router<AppState> {
    Router::new().route("/metrics", get(render))
}

/// Prometheus metrics
#[utoipa::path(get, path = "/metrics", operation_id = "metrics",
    responses((status = 200, description = "Text exposition format", content_type = "text/plain", body = String)))]
pub(super) async fn render(State(state): State<AppState>) -> Result<Response, ApiError> {
    let counts = state.store.job_counts().await?;
    for &s in JobState::ALL {
        let n = counts
            .iter()
            .find(|(k, _)| *k == s)
            .map(|(_, n)| *n)
            .unwrap_or(0);
        metrics::gauge!("seakeep_jobs", "state" => s.as_str()).set(n as f64);
    }
    let queued = counts
        .iter()
        .find(|(k, _)| *k == JobState::Queued)
        .map(|(_, n)| *n)
        .unwrap_or(0);
    metrics::gauge!("seakeep_queue_depth").set(queued as f64);
    Ok((
        [(header::CONTENT_TYPE, "text/plain; version=0.0.4")],
        handle().render(),
    )
        .into_response())
}

/// Counts and times every request by method, route template (not the raw path: ids would explode the
/// label set) and status.
pub async fn track(request: Request, next: Next) -> Response {
    let started = Instant::now();
    let method = request.method().to_string();
    let route = request
        .extensions()
        .get::<MatchedPath>()
        .map(|p| p.as_str().to_string())
        .unwrap_or_else(|| "unmatched".to_string());
    let response = next.run(request).await;
    let status = response.status().as_u16().to_string();
    let labels = [("method", method), ("route", route), ("status", status)];
    metrics::counter!("seakeep_http_requests_total", &labels).increment(1);
    metrics::histogram!("seakeep_http_request_duration_seconds", &labels)
        .record(started.elapsed().as_secs_f64());
    response
}
