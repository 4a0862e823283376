//! Studies over HTTP: `POST /v1/studies` (one training job per kind, response and trial, all enqueued
//! or none), `GET /v1/studies[/{id}]` (progress and the comparison table), cancel, and an event stream.

use std::collections::BTreeMap;
use std::convert::Infallible;
use std::time::Duration;

use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::routing::{get, post};
use axum::{Json, Router};
use futures_util::stream::{self, Stream};
use serde::Serialize;
use serde_json::Value;
use utoipa::ToSchema;

use super::error::{answers, ApiError, ErrorBody, OrNotFound};
use super::extract::ApiJson;
use super::jobs::MAX_ATTEMPTS;
use super::openapi::ResourceId;
use super::pagination::{Page, PageQuery};
use super::state::AppState;
use crate::jobs::study::{comparison, StudyRequest, TrialResult};
use crate::jobs::train::TrainRequest;
use crate::store::jobs::{CancelOutcome, JobState};
use crate::store::studies::StudyRow;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/studies", get(list_studies).post(create_study))
        .route("/v1/studies/{id}", get(get_study))
        .route("/v1/studies/{id}/cancel", post(cancel_study))
        .route("/v1/studies/{id}/events", get(study_events))
}

/// Train several operator kinds (and trials) on one dataset and compare them
///
/// Enqueues one training job per (kind, response, trial), all or none.
#[utoipa::path(post, path = "/v1/studies", operation_id = "createStudy",
    request_body(content = StudyRequest, content_type = "application/json"),
    security(("bearer" = [])),
    responses(
        (status = 202, description = "Queued", body = StudyView),
        answers::Enqueueing,
        (status = 409, description = "State conflict", body = ErrorBody),
    ))]
pub(super) async fn create_study(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<Value>,
) -> Result<(StatusCode, Json<StudyView>), ApiError> {
    let request: StudyRequest = serde_json::from_value(body)
        .map_err(|e| ApiError::Unprocessable(format!("invalid study request: {e}")))?;
    let (dataset, shape) =
        super::jobs::trainable_dataset(&state, &request.dataset_id, &request.responses.to_vec())
            .await?;
    let jobs = request.expand(shape).map_err(ApiError::Unprocessable)?;
    let name = match &request.name {
        Some(n) => super::datasets::check_name(n)?,
        None => format!("study-{}", &dataset.id[..8.min(dataset.id.len())]),
    };
    let stored = serde_json::to_value(&request).map_err(|e| ApiError::Internal(e.into()))?;
    let job_bodies: Vec<Value> = jobs
        .iter()
        .map(serde_json::to_value)
        .collect::<Result<_, _>>()
        .map_err(|e| ApiError::Internal(e.into()))?;
    let max_queued = i64::try_from(state.config.max_queued_jobs).unwrap_or(i64::MAX);
    let (study, _) = state
        .store
        .create_study(
            &name,
            &dataset.id,
            &stored,
            &job_bodies,
            MAX_ATTEMPTS,
            Some(max_queued),
        )
        .await??;
    state.workers.wake();
    Ok((
        StatusCode::ACCEPTED,
        Json(study_view(&state, &study).await?),
    ))
}

/// A study: its jobs by state, each trial's result, and the comparison table.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = Study)]
pub struct StudyView {
    pub id: String,
    pub name: String,
    pub dataset_id: String,
    /// The study request as stored (defaults filled in)
    #[schema(value_type = Object)]
    pub request: Value,
    pub created_at: String,
    /// How many training jobs the study enqueued
    pub jobs: usize,
    /// The number of the study's jobs in each state
    pub jobs_by_state: BTreeMap<JobState, usize>,
    /// True once every job has ended
    pub finished: bool,
    #[schema(schema_with = comparison_schema)]
    pub comparison: Value,
    pub trials: Vec<TrialResult>,
}

/// `jobs::study::comparison`'s table, described.
fn comparison_schema() -> utoipa::openapi::Object {
    use utoipa::openapi::schema::{ArrayBuilder, ObjectBuilder, Type};
    let row = ObjectBuilder::new()
        .schema_type(Type::Object)
        .required("kind")
        .required("response")
        .required("trials")
        .required("succeeded")
        .required("test_mse")
        .required("test_rel_l2")
        .required("model_ids");
    ObjectBuilder::new()
        .schema_type(Type::Object)
        .property("rows", ArrayBuilder::new().items(row))
        .property("best", ObjectBuilder::new().schema_type(Type::Object))
        .required("rows")
        .required("best")
        .description(Some(
            "rows: per kind and response, test_mse / test_rel_l2 / test_skill / test_fluct_rel_l2 / \
             train_seconds / inference_ms_per_record as {mean, std, n}, model_ids; best: per response \
             the kind with the lowest mean test MSE (relative L2 for tension)",
        ))
        .build()
}

/// The study with its jobs by state, each trial's result, and the comparison table.
pub async fn study_view(state: &AppState, study: &StudyRow) -> Result<StudyView, ApiError> {
    let jobs = state.store.jobs_of_study(&study.id).await?;
    let jobs_by_state = JobState::ALL
        .iter()
        .map(|&s| (s, jobs.iter().filter(|j| j.state == s).count()))
        .collect();
    let mut trials = Vec::with_capacity(jobs.len());
    for job in &jobs {
        let request: TrainRequest =
            serde_json::from_str(&job.request).map_err(|e| ApiError::Internal(e.into()))?;
        let run = state.store.runs_of_job(&job.id).await?.into_iter().next();
        let metrics: Value = run
            .as_ref()
            .and_then(|r| r.test_metrics.as_ref())
            .map(|m| m.0.clone())
            .unwrap_or(Value::Null);
        let model_id = match &run {
            Some(r) => state
                .store
                .models_of_run(&r.id)
                .await?
                .into_iter()
                .next()
                .map(|m| m.id),
            None => None,
        };
        trials.push(TrialResult {
            kind: request.model.clone().unwrap_or_default(),
            response: request
                .response
                .map(|r| r.name())
                .unwrap_or_default()
                .to_string(),
            seed: request.seed,
            job_id: job.id.clone(),
            state: job.state,
            run_id: run.as_ref().map(|r| r.id.clone()),
            model_id,
            test_mse: metrics["test_mse"].as_f64(),
            test_rel_l2: metrics["test_rel_l2"].as_f64(),
            test_skill: metrics["test_skill"].as_f64(),
            test_fluct_rel_l2: metrics["test_fluct_rel_l2"].as_f64(),
            train_seconds: run.as_ref().and_then(|r| r.train_seconds),
            inference_ms_per_record: metrics["inference_ms_per_record"].as_f64(),
        });
    }
    Ok(StudyView {
        id: study.id.clone(),
        name: study.name.clone(),
        dataset_id: study.dataset_id.clone(),
        request: study.request.0.clone(),
        created_at: study.created_at.clone(),
        jobs: jobs.len(),
        jobs_by_state,
        finished: jobs.iter().all(|j| j.state.is_terminal()),
        comparison: comparison(&trials),
        trials,
    })
}

async fn find_study(state: &AppState, id: &str) -> Result<StudyRow, ApiError> {
    state.store.study(id).await?.or_not_found("study", id)
}

/// Progress and the comparison table
#[utoipa::path(get, path = "/v1/studies/{id}", operation_id = "getStudy",
    params(ResourceId),
    responses(
        (status = 200, description = "Study", body = StudyView),
        answers::NotFound,
    ))]
pub(super) async fn get_study(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Json<StudyView>, ApiError> {
    let study = find_study(&state, &id).await?;
    Ok(Json(study_view(&state, &study).await?))
}

/// A study in a list: its jobs counted, not listed.
#[derive(Debug, Serialize, ToSchema)]
pub struct StudySummary {
    pub id: String,
    pub name: String,
    pub dataset_id: String,
    pub created_at: String,
    /// How many training jobs the study enqueued
    pub jobs: usize,
    /// True once every job has ended
    pub finished: bool,
}

/// List studies, newest first
#[utoipa::path(get, path = "/v1/studies", operation_id = "listStudies",
    params(PageQuery),
    responses(
        (status = 200, description = "A page of studies", body = inline(Page<StudySummary>)),
        answers::BadRequest,
    ))]
pub(super) async fn list_studies(
    State(state): State<AppState>,
    Query(q): Query<PageQuery>,
) -> Result<Json<Page<StudySummary>>, ApiError> {
    let limit = q.limit()?;
    let rows = state.store.studies(limit, q.before.as_deref()).await?;
    let mut items = Vec::with_capacity(rows.len());
    for s in rows {
        let jobs = state.store.jobs_of_study(&s.id).await?;
        items.push(StudySummary {
            jobs: jobs.len(),
            finished: jobs.iter().all(|j| j.state.is_terminal()),
            id: s.id,
            name: s.name,
            dataset_id: s.dataset_id,
            created_at: s.created_at,
        });
    }
    Ok(Json(Page::new(items, limit, |s: &StudySummary| {
        s.id.clone()
    })))
}

/// A study after a cancel: the study, and what the cancel did.
#[derive(Debug, Serialize, ToSchema)]
pub struct CancelledStudy {
    #[serde(flatten)]
    pub study: StudyView,
    /// Jobs cancelled before they started
    pub cancelled_now: usize,
    /// Running jobs asked to stop (they end as cancelled at their next check)
    pub stopping: usize,
}

/// Cancel every job of the study that has not finished
#[utoipa::path(post, path = "/v1/studies/{id}/cancel", operation_id = "cancelStudy",
    params(ResourceId),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Study", body = CancelledStudy),
        answers::Unauthorized,
        answers::NotFound,
    ))]
pub(super) async fn cancel_study(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Json<CancelledStudy>, ApiError> {
    let study = find_study(&state, &id).await?;
    let mut cancelled_now = 0;
    let mut stopping = 0;
    for job in state.store.jobs_of_study(&id).await? {
        match state.store.cancel_job(&job.id).await? {
            CancelOutcome::Cancelled(_) => cancelled_now += 1,
            CancelOutcome::Requested(_) => {
                state.workers.stop_running(&job.id);
                stopping += 1
            }
            CancelOutcome::AlreadyFinished(_) | CancelOutcome::NotFound => {}
        }
    }
    Ok(Json(CancelledStudy {
        study: study_view(&state, &study).await?,
        cancelled_now,
        stopping,
    }))
}

/// What `GET /v1/studies/{id}/events` sends: the study's progress.
#[derive(Debug, Serialize)]
struct Progress<'a> {
    jobs_by_state: &'a BTreeMap<JobState, usize>,
    finished: bool,
    comparison: &'a Value,
}

/// One server-sent event (Open API before 3.2: the schema describes each event)
#[derive(ToSchema)]
#[allow(dead_code)] // the frames are axum's `Event`s; this type documents them
pub(super) struct StudyEventFrame {
    #[schema(schema_with = study_event_kinds)]
    event: String,
    /// JSON text: the event's fields
    data: String,
}

fn study_event_kinds() -> utoipa::openapi::Object {
    super::openapi::string_enum(["progress", "finished"]).build()
}

/// Server-sent events: progress and the table each time they change, until every job ends (event finished)
#[utoipa::path(get, path = "/v1/studies/{id}/events", operation_id = "studyEvents",
    params(ResourceId),
    responses(
        (status = 200, description = "text/event-stream", content_type = "text/event-stream", body = inline(StudyEventFrame)),
        answers::NotFound,
    ))]
pub(super) async fn study_events(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    find_study(&state, &id).await?;
    let events = stream::unfold(
        (state, id, String::new(), false),
        |(state, id, last, done)| async move {
            if done {
                return None;
            }
            loop {
                let study = state.store.study(&id).await.ok().flatten()?;
                let view = study_view(&state, &study).await.ok()?;
                let summary = Progress {
                    jobs_by_state: &view.jobs_by_state,
                    finished: view.finished,
                    comparison: &view.comparison,
                };
                let text = serde_json::to_string(&summary).ok()?;
                if text != last {
                    let event = Event::default()
                        .event(if view.finished {
                            "finished"
                        } else {
                            "progress"
                        })
                        .data(text.clone());
                    return Some((Ok(event), (state, id, text, view.finished)));
                }
                tokio::time::sleep(Duration::from_millis(500)).await;
            }
        },
    );
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}
