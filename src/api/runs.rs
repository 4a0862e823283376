//! Runs and their metric history: `GET /v1/runs` (filtered list), `GET /v1/runs/{id}` and `GET /v1/runs/{id}/metrics?name=&since_step=`,
//! cheap enough for a dashboard to poll with `since_step` set to the last step it has.

use axum::extract::{Path, Query, State};
use axum::routing::get;
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::{IntoParams, ToSchema};

use super::error::{answers, ApiError, ErrorBody, OrNotFound};
use super::openapi::ResourceId;
use super::pagination::{state_filter, Page, PageQuery};
use super::state::AppState;
use crate::store::runs::{MetricPoint, RunFilter, RunRow, RunState};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/runs", get(list_runs))
        .route("/v1/runs/{id}", get(get_run))
        .route("/v1/runs/{id}/metrics", get(run_metrics))
}

/// One training trial.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = Run)]
pub struct RunView {
    pub id: String,
    pub job_id: String,
    pub trial: i64,
    pub kind: String,
    pub response: String,
    pub dataset_id: String,
    #[schema(inline)]
    pub state: RunState,
    #[schema(value_type = Object)]
    pub params: Value,
    pub code_version: String,
    /// as Model.metrics: test_mse, test_rel_l2, trivial_test_mse, trivial_test_rel_l2, test_skill, test_fluct_rel_l2, trivial_test_fluct_rel_l2, best_epoch, epochs, iterations, split_sizes, parameters, inference_ms_per_record
    #[schema(value_type = Option<Object>)]
    pub test_metrics: Option<Value>,
    pub train_seconds: Option<f64>,
    pub started_at: String,
    pub finished_at: Option<String>,
    /// The models registered from the run (`GET /v1/runs` and `GET /v1/runs/{id}`; not in a job's runs)
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Vec<String>)]
    pub model_ids: Option<Vec<String>>,
}

impl From<RunRow> for RunView {
    fn from(r: RunRow) -> RunView {
        RunView {
            id: r.id,
            job_id: r.job_id,
            trial: r.trial,
            kind: r.kind,
            response: r.response,
            dataset_id: r.dataset_id,
            state: r.state,
            params: r.params.0,
            code_version: r.code_version,
            test_metrics: r.test_metrics.map(|m| m.0),
            train_seconds: r.train_seconds,
            started_at: r.started_at,
            finished_at: r.finished_at,
            model_ids: None,
        }
    }
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct RunsQuery {
    /// Page size (1..500, default 50)
    #[param(minimum = 1, maximum = 500)]
    limit: Option<i64>,
    /// Cursor: runs older than this id
    before: Option<String>,
    /// Only runs of this job
    job_id: Option<String>,
    /// Only this model kind
    #[param(schema_with = super::pagination::kind_schema)]
    kind: Option<String>,
    /// Only this response
    #[param(value_type = Option<crate::dataset::Response>)]
    response: Option<String>,
    /// Only runs on this dataset
    dataset_id: Option<String>,
    /// Only runs in this state
    #[param(inline, value_type = Option<RunState>)]
    state: Option<String>,
}

/// Runs, newest first, optionally filtered
///
/// Filtered by any of job_id, kind, response, dataset_id, state.
#[utoipa::path(get, path = "/v1/runs", operation_id = "listRuns",
    params(RunsQuery),
    responses(
        (status = 200, description = "A page of runs", body = inline(Page<RunView>)),
        (status = 400, description = "Bad limit, or a kind, response or state that is none of the listed values", body = ErrorBody),
    ))]
pub(super) async fn list_runs(
    State(state): State<AppState>,
    Query(q): Query<RunsQuery>,
) -> Result<Json<Page<RunView>>, ApiError> {
    let limit = PageQuery {
        limit: q.limit,
        before: None,
    }
    .limit()?;
    super::pagination::check_filters(q.response.as_deref(), q.kind.as_deref())?;
    let wanted = state_filter::<RunState>(q.state.as_deref())?;
    let filter = RunFilter {
        before: q.before.as_deref(),
        job_id: q.job_id.as_deref(),
        kind: q.kind.as_deref(),
        response: q.response.as_deref(),
        dataset_id: q.dataset_id.as_deref(),
        state: wanted,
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
            RunView {
                model_ids: Some(ids),
                ..RunView::from(run)
            }
        })
        .collect();
    Ok(Json(Page::new(items, limit, |r: &RunView| r.id.clone())))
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
    state.store.run(id).await?.or_not_found("run", id)
}

/// A run (one training trial)
#[utoipa::path(get, path = "/v1/runs/{id}", operation_id = "getRun",
    params(ResourceId),
    responses(
        (status = 200, description = "Run", body = RunView),
        answers::NotFound,
    ))]
pub(super) async fn get_run(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Json<RunView>, ApiError> {
    let run = find_run(&state, &id).await?;
    let models = model_ids(&state, &id).await?;
    Ok(Json(RunView {
        model_ids: Some(models),
        ..RunView::from(run)
    }))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct MetricsQuery {
    /// train_loss, val_loss, lr, epoch_seconds
    name: Option<String>,
    since_step: Option<i64>,
    #[param(minimum = 1, maximum = 100000)]
    limit: Option<i64>,
}

/// A run's metric history.
#[derive(Debug, Serialize, ToSchema)]
pub struct MetricHistory {
    pub run_id: String,
    #[schema(inline)]
    pub metrics: Vec<MetricPointView>,
    /// The largest step of `metrics`; null when there are none
    #[schema(required = true)]
    pub last_step: Option<i64>,
}

/// One logged value.
#[derive(Debug, Serialize, ToSchema)]
pub struct MetricPointView {
    pub name: String,
    pub step: i64,
    pub value: f64,
    /// Unix milliseconds when the value was logged
    pub wall_ms: i64,
}

impl From<MetricPoint> for MetricPointView {
    fn from(p: MetricPoint) -> MetricPointView {
        MetricPointView {
            name: p.name,
            step: p.step,
            value: p.value,
            wall_ms: p.wall_ms,
        }
    }
}

const MAX_POINTS: i64 = 100_000;

/// Metric history
#[utoipa::path(get, path = "/v1/runs/{id}/metrics", operation_id = "runMetrics",
    params(ResourceId, MetricsQuery),
    responses(
        (status = 200, description = "History", body = MetricHistory),
        answers::BadRequest,
        answers::NotFound,
    ))]
pub(super) async fn run_metrics(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
    Query(q): Query<MetricsQuery>,
) -> Result<Json<MetricHistory>, ApiError> {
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
    Ok(Json(MetricHistory {
        run_id: id,
        metrics: points.into_iter().map(MetricPointView::from).collect(),
        last_step,
    }))
}
