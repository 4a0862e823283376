//! Studies over HTTP: `POST /v1/studies` (one training job per kind, response and trial, all enqueued
//! or none), `GET /v1/studies[/{id}]` (progress and the comparison table), cancel, and an event stream.

use std::convert::Infallible;
use std::time::Duration;

use axum::extract::{Path, Query, State};
use axum::http::StatusCode;
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::routing::{get, post};
use axum::{Json, Router};
use futures_util::stream::{self, Stream};
use serde_json::{json, Value};

use super::error::ApiError;
use super::extract::ApiJson;
use super::jobs::MAX_ATTEMPTS;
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

async fn create_study(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<Value>,
) -> Result<(StatusCode, Json<Value>), ApiError> {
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

/// The study with its jobs by state, each trial's result, and the comparison table.
pub async fn study_view(state: &AppState, study: &StudyRow) -> Result<Value, ApiError> {
    let jobs = state.store.jobs_of_study(&study.id).await?;
    let mut by_state = serde_json::Map::new();
    for &s in JobState::ALL {
        by_state.insert(
            s.as_str().into(),
            json!(jobs.iter().filter(|j| j.state == s).count()),
        );
    }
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
    let finished = jobs.iter().all(|j| j.state.is_terminal());
    Ok(json!({
        "id": study.id,
        "name": study.name,
        "dataset_id": study.dataset_id,
        "request": study.request,
        "created_at": study.created_at,
        "jobs": jobs.len(),
        "jobs_by_state": by_state,
        "finished": finished,
        "comparison": comparison(&trials),
        "trials": trials,
    }))
}

async fn find_study(state: &AppState, id: &str) -> Result<StudyRow, ApiError> {
    state
        .store
        .study(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no study with id '{id}'")))
}

async fn get_study(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let study = find_study(&state, &id).await?;
    Ok(Json(study_view(&state, &study).await?))
}

async fn list_studies(
    State(state): State<AppState>,
    Query(q): Query<PageQuery>,
) -> Result<Json<Page<Value>>, ApiError> {
    let limit = q.limit()?;
    let rows = state.store.studies(limit, q.before.as_deref()).await?;
    let mut items = Vec::with_capacity(rows.len());
    for s in &rows {
        let jobs = state.store.jobs_of_study(&s.id).await?;
        items.push(json!({
            "id": s.id, "name": s.name, "dataset_id": s.dataset_id, "created_at": s.created_at,
            "jobs": jobs.len(),
            "finished": jobs.iter().all(|j| j.state.is_terminal()),
        }));
    }
    Ok(Json(Page::new(items, limit, |v: &Value| {
        v["id"].as_str().unwrap_or_default().to_string()
    })))
}

async fn cancel_study(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    let study = find_study(&state, &id).await?;
    let mut cancelled = 0;
    let mut stopping = 0;
    for job in state.store.jobs_of_study(&id).await? {
        match state.store.cancel_job(&job.id).await? {
            CancelOutcome::Cancelled(_) => cancelled += 1,
            CancelOutcome::Requested(_) => {
                state.workers.stop_running(&job.id);
                stopping += 1
            }
            CancelOutcome::AlreadyFinished(_) | CancelOutcome::NotFound => {}
        }
    }
    let mut view = study_view(&state, &study).await?;
    view["cancelled_now"] = json!(cancelled);
    view["stopping"] = json!(stopping);
    Ok(Json(view))
}

/// The study's progress (jobs by state and the comparison) each time it changes, until every job ends.
async fn study_events(
    State(state): State<AppState>,
    Path(id): Path<String>,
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
                let summary = json!({"jobs_by_state": view["jobs_by_state"], "finished": view["finished"],
                                  "comparison": view["comparison"]});
                let text = summary.to_string();
                if text != last {
                    let finished = view["finished"].as_bool().unwrap_or(false);
                    let event = Event::default()
                        .event(if finished { "finished" } else { "progress" })
                        .data(text.clone());
                    return Some((Ok(event), (state, id, text, finished)));
                }
                tokio::time::sleep(Duration::from_millis(500)).await;
            }
        },
    );
    Ok(Sse::new(events).keep_alive(KeepAlive::default()))
}
