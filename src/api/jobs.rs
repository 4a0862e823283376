//! Jobs over HTTP: list, get, cancel, and the server-sent event stream of a job's changes.

use std::convert::Infallible;
use std::time::Duration;

use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::routing::{get, post};
use axum::{Json, Router};
use futures_util::stream::{self, Stream};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::{IntoParams, ToSchema};

use super::error::{answers, ApiError, ErrorBody, OrNotFound};
use super::extract::ApiJson;
use super::openapi::ResourceId;
use super::pagination::{state_filter, Page, PageQuery};
use super::state::AppState;
use crate::jobs::train::{load_parent, DatasetShape, Parent, TrainRequest};
use crate::store::jobs::{
    CancelOutcome, Enqueued, GeneratedDataset, JobKind, JobRow, JobState, NewJob,
};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/jobs", get(list_jobs).post(create_job))
        .route("/v1/jobs/{id}", get(get_job))
        .route("/v1/jobs/{id}/cancel", post(cancel_job))
        .route("/v1/jobs/{id}/events", get(job_events))
}

/// A job: a generation, a training or an assessment, queued, running or finished.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = Job)]
pub struct JobView {
    pub id: String,
    #[schema(inline)]
    pub kind: JobKind,
    #[schema(inline)]
    pub state: JobState,
    #[schema(minimum = 0, maximum = 1)]
    pub progress: f64,
    pub message: Option<String>,
    pub error: Option<String>,
    pub attempts: i64,
    pub max_attempts: i64,
    pub cancel_requested: bool,
    pub dataset_id: Option<String>,
    #[schema(value_type = Object)]
    pub request: Value,
    #[schema(value_type = Option<Object>)]
    pub result: Option<Value>,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    pub updated_at: String,
    /// Only on GET /v1/jobs/{id}
    #[serde(skip_serializing_if = "Option::is_none")]
    #[schema(value_type = Vec<super::runs::RunView>)]
    pub runs: Option<Vec<super::runs::RunView>>,
}

fn parse_json(text: &str) -> Value {
    serde_json::from_str(text).unwrap_or(Value::Null)
}

impl From<JobRow> for JobView {
    fn from(j: JobRow) -> Self {
        JobView {
            request: parse_json(&j.request),
            result: j.result.map(|r| r.0),
            id: j.id,
            kind: j.kind,
            state: j.state,
            progress: j.progress,
            message: j.message,
            error: j.error,
            attempts: j.attempts,
            max_attempts: j.max_attempts,
            cancel_requested: j.cancel_requested,
            dataset_id: j.dataset_id,
            created_at: j.created_at,
            started_at: j.started_at,
            finished_at: j.finished_at,
            updated_at: j.updated_at,
            runs: None,
        }
    }
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct JobListQuery {
    #[param(inline, value_type = Option<JobState>)]
    state: Option<String>,
    #[serde(flatten)]
    #[param(ignore)]
    page: PageQuery,
}

/// List jobs, newest first
#[utoipa::path(get, path = "/v1/jobs", operation_id = "listJobs",
    params(PageQuery, JobListQuery),
    responses(
        (status = 200, description = "A page of jobs", body = inline(Page<JobView>)),
        answers::BadRequest,
    ))]
pub(super) async fn list_jobs(
    State(state): State<AppState>,
    Query(q): Query<JobListQuery>,
) -> Result<Json<Page<JobView>>, ApiError> {
    let wanted = state_filter::<JobState>(q.state.as_deref())?;
    let limit = q.page.limit()?;
    let rows = state
        .store
        .jobs(wanted, limit, q.page.before.as_deref())
        .await?;
    let items = rows.into_iter().map(JobView::from).collect();
    Ok(Json(Page::new(items, limit, |j: &JobView| j.id.clone())))
}

pub(super) async fn find_job(state: &AppState, id: &str) -> Result<JobRow, ApiError> {
    state.store.job(id).await?.or_not_found("job", id)
}

/// A job with its runs
#[utoipa::path(get, path = "/v1/jobs/{id}", operation_id = "getJob",
    params(ResourceId),
    responses(
        (status = 200, description = "Job", body = JobView),
        answers::NotFound,
    ))]
pub(super) async fn get_job(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Json<JobView>, ApiError> {
    let job = find_job(&state, &id).await?;
    let runs = state
        .store
        .runs_of_job(&id)
        .await?
        .into_iter()
        .map(super::runs::RunView::from)
        .collect();
    Ok(Json(JobView {
        runs: Some(runs),
        ..JobView::from(job)
    }))
}

/// Cancel a queued job, or stop a running one at its next batch
#[utoipa::path(post, path = "/v1/jobs/{id}/cancel", operation_id = "cancelJob",
    params(ResourceId),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Cancelled or stopping", body = JobView),
        answers::Unauthorized,
        answers::NotFound,
        (status = 409, description = "State conflict", body = ErrorBody),
    ))]
pub(super) async fn cancel_job(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Json<JobView>, ApiError> {
    match state.store.cancel_job(&id).await? {
        CancelOutcome::Cancelled(job) => Ok(Json(job.into())),
        CancelOutcome::Requested(job) => {
            // Recorded in the store; a job running in this process stops at its next batch.
            state.workers.stop_running(&id);
            Ok(Json(job.into()))
        }
        CancelOutcome::AlreadyFinished(job) => Err(ApiError::Conflict(format!(
            "job {id} has already finished (state '{}'); only queued or running jobs can be cancelled",
            job.state
        ))),
        CancelOutcome::NotFound => Err(ApiError::no("job", &id)),
    }
}

const EVENT_POLL: Duration = Duration::from_millis(250);

/// One server-sent event (Open API before 3.2: the schema describes each event)
#[derive(ToSchema)]
#[allow(dead_code)] // the frames are axum's `Event`s; this type documents them
pub(super) struct JobEventFrame {
    #[schema(schema_with = job_event_kinds)]
    event: String,
    /// JSON text: the event's fields
    data: String,
    /// Sequence number; send it back as Last-Event-ID to resume
    id: String,
}

/// The `kind`s of the events the store records for a job (`store::jobs`).
fn job_event_kinds() -> utoipa::openapi::Object {
    super::openapi::string_enum(["state", "progress", "cancel_requested"]).build()
}

/// Server-sent events: state changes and per-epoch progress, replayed then followed until the job ends
///
/// Replays the job's events from the start (or after `Last-Event-ID`) and follows new ones until the
/// job reaches a terminal state.
#[utoipa::path(get, path = "/v1/jobs/{id}/events", operation_id = "jobEvents",
    params(ResourceId, ("Last-Event-ID" = Option<String>, Header, nullable = false)),
    responses(
        (status = 200, description = "text/event-stream; events state, progress, cancel_requested",
            body = inline(JobEventFrame), content_type = "text/event-stream"),
        answers::NotFound,
    ))]
pub(super) async fn job_events(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
    headers: HeaderMap,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    find_job(&state, &id).await?;
    let after = headers
        .get("last-event-id")
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<i64>().ok())
        .unwrap_or(0);
    struct Cursor {
        state: AppState,
        id: String,
        after: i64,
        buffered: std::collections::VecDeque<Event>,
        done: bool,
    }
    let cursor = Cursor {
        state,
        id,
        after,
        buffered: Default::default(),
        done: false,
    };
    let events = stream::unfold(cursor, |mut c| async move {
        loop {
            if let Some(e) = c.buffered.pop_front() {
                return Some((Ok(e), c));
            }
            if c.done {
                return None;
            }
            match c.state.store.job_events(&c.id, c.after, 200).await {
                Ok(rows) if !rows.is_empty() => {
                    for row in rows {
                        c.after = row.seq;
                        let terminal = row.kind == "state"
                            && parse_json(&row.data)["state"]
                                .as_str()
                                .and_then(|s| s.parse::<JobState>().ok())
                                .is_some_and(JobState::is_terminal);
                        c.buffered.push_back(
                            Event::default()
                                .id(row.seq.to_string())
                                .event(row.kind)
                                .data(row.data),
                        );
                        if terminal {
                            c.done = true;
                        }
                    }
                }
                Ok(_) => tokio::time::sleep(EVENT_POLL).await,
                Err(e) => {
                    tracing::warn!(job = %c.id, "event stream read failed: {e}");
                    return None;
                }
            }
        }
    });
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}

/// Attempts a job gets before a crash loop marks it failed.
pub const MAX_ATTEMPTS: i64 = 3;
const MAX_KEY_CHARS: usize = 200;

/// The `Idempotency-Key` header `submit` honours, for an operation's `params(...)`: visible ASCII
/// (what `HeaderValue::to_str` takes), 1 to `MAX_KEY_CHARS` characters, no whitespace around (HTTP
/// trims it).
#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Header)]
#[allow(dead_code)] // `submit` reads the header from the HeaderMap; this type documents it
pub(super) struct IdempotencyKey {
    /// A retry with the same key and body answers the first submission's job (200) instead of
    /// enqueuing another; the same key with another body is a 409
    #[serde(rename = "Idempotency-Key")]
    #[param(
        min_length = 1,
        max_length = 200,
        pattern = r"^[\x21-\x7e]([\t\x20-\x7e]*[\x21-\x7e])?$",
        nullable = false
    )]
    key: Option<String>,
}

/// Enqueues a validated job, honouring an `Idempotency-Key` header: a repeat of the same request with
/// the same key returns the first job (200), the same key with another request is a 409.
pub async fn submit(
    state: &AppState,
    kind: JobKind,
    request: &Value,
    client_body: &Value,
    headers: &HeaderMap,
    dataset_id: Option<&str>,
    generates: Option<&GeneratedDataset<'_>>,
) -> Result<(StatusCode, JobView), ApiError> {
    let key = match headers.get("idempotency-key") {
        None => None,
        Some(v) => {
            let k = v.to_str().map_err(|_| {
                ApiError::BadRequest("Idempotency-Key must be visible ASCII".into())
            })?;
            if k.is_empty() || k.len() > MAX_KEY_CHARS {
                return Err(ApiError::BadRequest(format!(
                    "Idempotency-Key must be 1 to {MAX_KEY_CHARS} characters"
                )));
            }
            Some(k)
        }
    };
    // serde_json's maps are ordered, so equal bodies serialise to equal text.
    let digest = crate::dataset::summary::sha256_hex(client_body.to_string().as_bytes());
    let idempotency = key.map(|k| (k, digest.as_str()));
    let max_queued = i64::try_from(state.config.max_queued_jobs).unwrap_or(i64::MAX);
    match state
        .store
        .enqueue_job(
            NewJob {
                kind,
                request,
                idempotency,
                max_attempts: MAX_ATTEMPTS,
                dataset_id,
                generates,
            },
            Some(max_queued),
        )
        .await?
    {
        Enqueued::Created(job) => {
            state.workers.wake();
            Ok((StatusCode::ACCEPTED, job.into()))
        }
        Enqueued::Existing(job) => Ok((StatusCode::OK, job.into())),
        Enqueued::KeyReused(job) => Err(ApiError::Conflict(format!(
            "Idempotency-Key was already used for job {} with a different request",
            job.id
        ))),
        Enqueued::QueueFull(full) => Err(full.into()),
    }
}

/// The dataset a training request names, if it exists, is ready and holds every response asked for;
/// with the record shape the request is checked against.
pub async fn trainable_dataset(
    state: &AppState,
    dataset_id: &str,
    responses: &[crate::dataset::Response],
) -> Result<(crate::store::datasets::DatasetRow, DatasetShape), ApiError> {
    let dataset = state.store.dataset(dataset_id).await?.ok_or_else(|| {
        ApiError::Unprocessable(format!("dataset_id '{dataset_id}' names no dataset"))
    })?;
    if dataset.status != crate::store::datasets::DatasetStatus::Ready {
        return Err(ApiError::Conflict(format!(
            "dataset {} is '{}'; train on it once it is ready",
            dataset.id, dataset.status
        )));
    }
    let summary: &Value = dataset.summary.as_deref().unwrap_or(&Value::Null);
    for response in responses {
        let has = summary["responses"]
            .as_array()
            .is_some_and(|r| r.iter().any(|v| v == response.name()));
        if !has {
            return Err(ApiError::Unprocessable(format!(
                "dataset {} has no '{}' records (it has {})",
                dataset.id,
                response.name(),
                summary["responses"]
            )));
        }
    }
    let shape = DatasetShape {
        nt: summary["nt"].as_u64().unwrap_or(0) as usize,
        varying_ic: summary["nonzero_ic"].as_bool().unwrap_or(false),
    };
    Ok((dataset, shape))
}

/// The model a fine-tuning names, loaded (so a broken checkpoint is refused now, not by the worker).
async fn parent_model(state: &AppState, id: &str) -> Result<Parent, ApiError> {
    let row = state
        .store
        .model(id)
        .await?
        .ok_or_else(|| ApiError::Unprocessable(format!("from_model '{id}' names no model")))?;
    let artifacts = state.store.artifacts().clone();
    tokio::task::spawn_blocking(move || load_parent(&artifacts, &row))
        .await
        .map_err(|e| ApiError::Internal(e.into()))?
        .map_err(|e| ApiError::Internal(anyhow::anyhow!(e)))
}

/// Submit a training job
///
/// The request is checked against its dataset now (the dataset is ready and holds the response, or
/// each of `responses`; the kind, preset or spec fits its records), so a bad job never reaches a worker.
#[utoipa::path(post, path = "/v1/jobs", operation_id = "createJob",
    params(IdempotencyKey),
    request_body(content = TrainRequest, content_type = "application/json"),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "The job first submitted with this Idempotency-Key", body = JobView),
        (status = 202, description = "Queued", body = JobView),
        answers::Enqueueing,
        (status = 409, description = "State conflict", body = ErrorBody),
    ))]
pub(super) async fn create_job(
    State(state): State<AppState>,
    headers: HeaderMap,
    ApiJson(body): ApiJson<Value>,
) -> Result<(StatusCode, Json<JobView>), ApiError> {
    // the error names the field's path (normalizer, training.budget, ...)
    let request: TrainRequest = serde_path_to_error::deserialize(body.clone())
        .map_err(|e| ApiError::Unprocessable(format!("invalid training request: {e}")))?;
    let targets = request.targets().map_err(ApiError::Unprocessable)?;
    let (dataset, shape) = trainable_dataset(&state, &request.dataset_id, &targets).await?;
    let parent = match &request.from_model {
        None => None,
        Some(id) => Some(parent_model(&state, id).await?),
    };
    request
        .resolve_with(shape, None, parent.as_ref())
        .map_err(ApiError::Unprocessable)?;
    if let Some(name) = &request.name {
        super::datasets::check_name(name)?;
    }
    let stored = serde_json::to_value(&request).map_err(|e| ApiError::Internal(e.into()))?;
    let (status, job) = submit(
        &state,
        JobKind::Train,
        &stored,
        &body,
        &headers,
        Some(&dataset.id),
        None,
    )
    .await?;
    Ok((status, Json(job)))
}
