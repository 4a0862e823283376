//! Runs and their metric history: `GET /v1/runs` (filtered list), `GET /v1/runs/{id}` and `GET /v1/runs/{id}/metrics?name=&since_step=`,
//! cheap enough for a dashboard to poll with `since_step` set to the last step it has.

use axum::extract::{Path, Query, State};
use axum::routing::get;
use axum::{Json, Router};
use serde::Deserialize;
use serde_json::{json, Value};

use super::error::ApiError;
use super::pagination::{Page, PageQuery};
use super::state::AppState;
use crate::store::runs::{RunFilter, RunRow};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/runs", get(list_runs))
        .route("/v1/runs/{id}", get(get_run))
        .route("/v1/runs/{id}/metrics", get(run_metrics))
}

pub fn run_view(r: RunRow) -> Value {
    json!({
        "id": r.id,
        "job_id": r.job_id,
        "trial": r.trial,
        "kind": r.kind,
        "response": r.response,
        "dataset_id": r.dataset_id,
        "state": r.state,
        "params": r.params,
        "code_version": r.code_version,
        "test_metrics": r.test_metrics,
        "train_seconds": r.train_seconds,
        "started_at": r.started_at,
        "finished_at": r.finished_at,
    })
}

#[derive(Debug, Deserialize)]
struct RunsQuery {
    limit: Option<i64>,
    before: Option<String>,
    job_id: Option<String>,
    kind: Option<String>,
    response: Option<String>,
    dataset_id: Option<String>,
    state: Option<String>,
}

/// `GET /v1/runs`: newest first, filtered by any of job_id, kind, response, dataset_id, state.
async fn list_runs(
    State(state): State<AppState>,
    Query(q): Query<RunsQuery>,
) -> Result<Json<Page<Value>>, ApiError> {
    let limit = PageQuery {
        limit: q.limit,
        before: None,
    }
    .limit()?;
    let filter = RunFilter {
        before: q.before.as_deref(),
        job_id: q.job_id.as_deref(),
        kind: q.kind.as_deref(),
        response: q.response.as_deref(),
        dataset_id: q.dataset_id.as_deref(),
        state: q.state.as_deref(),
    };
    let rows = state.store.runs(&filter, limit).await?;
    let ids: Vec<String> = rows.iter().map(|r| r.id.clone()).collect();
    let mut models: std::collections::HashMap<String, Vec<String>> = Default::default();
    for (run, model) in state.store.models_of_runs(&ids).await? {
        models.entry(run).or_default().push(model);
    }
    let items = rows
        .into_iter()
        .map(|run| {
            let ids = models.remove(&run.id).unwrap_or_default();
            let mut view = run_view(run);
            view["model_ids"] = json!(ids);
            view
        })
        .collect();
    Ok(Json(Page::new(items, limit, |r: &Value| {
        r["id"].as_str().unwrap_or_default().to_string()
    })))
}

/// The models registered from a run (one, or none while it trains or when it failed).
async fn model_ids(state: &AppState, run_id: &str) -> Result<Vec<String>, ApiError> {
    Ok(state
        .store
        .models_of_run(run_id)
        .await?
        .into_iter()
        .map(|m| m.id)
        .collect())
}

async fn find_run(state: &AppState, id: &str) -> Result<RunRow, ApiError> {
    state
        .store
        .run(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no run with id '{id}'")))
}

async fn get_run(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let run = find_run(&state, &id).await?;
    let models = model_ids(&state, &id).await?;
    let mut view = run_view(run);
    view["model_ids"] = json!(models);
    Ok(Json(view))
}

#[derive(Debug, Deserialize)]
struct MetricsQuery {
    name: Option<String>,
    since_step: Option<i64>,
    limit: Option<i64>,
}

const MAX_POINTS: i64 = 100_000;

async fn run_metrics(
    State(state): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<MetricsQuery>,
) -> Result<Json<Value>, ApiError> {
    find_run(&state, &id).await?;
    let limit = match q.limit {
        None => MAX_POINTS,
        Some(l) if (1..=MAX_POINTS).contains(&l) => l,
        Some(l) => {
            return Err(ApiError::BadRequest(format!(
                "limit must be between 1 and {MAX_POINTS}, got {l}"
            )))
        }
    };
    let points = state
        .store
        .metric_history(&id, q.name.as_deref(), q.since_step, limit)
        .await?;
    let last_step = points.iter().map(|p| p.step).max();
    Ok(Json(
        json!({"run_id": id, "metrics": points, "last_step": last_step}),
    ))
}
