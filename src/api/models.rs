//! Registered models over HTTP: list, get, delete, and download of the checkpoint directory as a zip.
//! A model's `responses` lists what it answers for (several for a multi-response model; `response` is
//! the first), and `?response=X` lists every model that answers for X.

use axum::extract::{Path, Query, State};
use axum::http::header;
use axum::response::IntoResponse;
use axum::routing::get;
use axum::{Json, Router};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use utoipa::{IntoParams, ToSchema};

use super::error::{answers, ApiError, ErrorBody, OrNotFound};
use super::openapi::ResourceId;
use super::pagination::{Page, PageQuery};
use super::state::AppState;
use crate::store::models::ModelRow;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/models", get(list_models))
        .route("/v1/models/{id}", get(get_model).delete(delete_model))
        .route("/v1/models/{id}/checkpoint", get(download_checkpoint))
}

/// A registered model.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = Model)]
pub struct ModelView {
    pub id: String,
    pub name: String,
    pub kind: String,
    /// The response, or a multi-response model's first
    #[schema(value_type = crate::dataset::Response)]
    pub response: String,
    /// Every response the model answers for, in the order of its outputs (one for a single-response model)
    #[schema(value_type = Vec<crate::dataset::Response>, min_items = 1)]
    pub responses: Vec<String>,
    pub run_id: Option<String>,
    pub dataset_id: Option<String>,
    pub varying_ic: bool,
    pub nt: i64,
    pub dt: f64,
    /// test_mse, test_rel_l2, trivial_test_mse, trivial_test_rel_l2, test_skill (1 − test_mse / trivial_test_mse), test_fluct_rel_l2 and trivial_test_fluct_rel_l2 (relative L2 of the fluctuation about each record's own time mean), best_epoch, epochs, split_sizes, parameters; for a fine-tuned model from_model: {model_id, normalizer}, the model it started from; for a multi-response model responses and per_response: {response: {test_mse, test_rel_l2, test_skill, test_fluct_rel_l2, trivial_test_mse, trivial_test_rel_l2, trivial_test_fluct_rel_l2}} (the top-level metrics are its first response's)
    #[schema(value_type = Object)]
    pub metrics: Value,
    pub created_at: String,
}

impl From<&ModelRow> for ModelView {
    fn from(m: &ModelRow) -> ModelView {
        ModelView {
            id: m.id.clone(),
            name: m.name.clone(),
            kind: m.kind.clone(),
            response: m.response.clone(),
            responses: m.responses(),
            run_id: m.run_id.clone(),
            dataset_id: m.dataset_id.clone(),
            varying_ic: m.varying_ic,
            nt: m.nt,
            dt: m.dt,
            metrics: m.metrics.0.clone(),
            created_at: m.created_at.clone(),
        }
    }
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct ModelListQuery {
    /// Models that answer for this response, multi-response models among them
    #[param(value_type = Option<crate::dataset::Response>)]
    response: Option<String>,
    #[param(schema_with = super::pagination::kind_schema)]
    kind: Option<String>,
    #[serde(flatten)]
    #[param(ignore)]
    page: PageQuery,
}

/// List models, newest first
#[utoipa::path(get, path = "/v1/models", operation_id = "listModels",
    params(PageQuery, ModelListQuery),
    responses(
        (status = 200, description = "A page of models", body = inline(Page<ModelView>)),
        answers::BadRequest,
    ))]
pub(super) async fn list_models(
    State(state): State<AppState>,
    Query(q): Query<ModelListQuery>,
) -> Result<Json<Page<ModelView>>, ApiError> {
    super::pagination::check_filters(q.response.as_deref(), q.kind.as_deref())?;
    let limit = q.page.limit()?;
    let rows = state
        .store
        .models(
            q.response.as_deref(),
            q.kind.as_deref(),
            limit,
            q.page.before.as_deref(),
        )
        .await?;
    let items = rows.iter().map(ModelView::from).collect();
    Ok(Json(Page::new(items, limit, |m: &ModelView| m.id.clone())))
}

pub(super) async fn find_model(state: &AppState, id: &str) -> Result<ModelRow, ApiError> {
    state.store.model(id).await?.or_not_found("model", id)
}

/// A model
#[utoipa::path(get, path = "/v1/models/{id}", operation_id = "getModel",
    params(ResourceId),
    responses(
        (status = 200, description = "Model", body = ModelView),
        answers::NotFound,
    ))]
pub(super) async fn get_model(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Json<ModelView>, ApiError> {
    Ok(Json(ModelView::from(&find_model(&state, &id).await?)))
}

/// What a delete answers.
#[derive(Debug, Serialize, ToSchema)]
pub struct Deleted {
    pub deleted: String,
}

/// Delete a model and its checkpoint
#[utoipa::path(delete, path = "/v1/models/{id}", operation_id = "deleteModel",
    params(ResourceId),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Deleted", body = inline(Deleted)),
        answers::Unauthorized,
        answers::NotFound,
        (status = 409, description = "The model is a member of a platform (the message names it); delete the platform first", body = ErrorBody),
    ))]
pub(super) async fn delete_model(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Json<Deleted>, ApiError> {
    let platforms = state.store.platforms_of_model(&id).await?;
    if !platforms.is_empty() {
        return Err(ApiError::Conflict(format!(
            "model {id} belongs to platform(s) {}; delete those platforms first",
            platforms.join(", ")
        )));
    }
    let model = state
        .store
        .delete_model(&id)
        .await?
        .or_not_found("model", &id)?;
    state.inference.evict(&id);
    if let Err(e) = state.store.artifacts().remove(&model.checkpoint_path).await {
        tracing::warn!(model = %id, "cannot remove checkpoint {}: {e}", model.checkpoint_path);
    }
    Ok(Json(Deleted { deleted: id }))
}

/// The checkpoint directory as a zip (weights.safetensors, model.json)
///
/// The checkpoint directory (weights, spec, normaliser) zipped; unzip it and `seakeep predict --model DIR`.
#[utoipa::path(get, path = "/v1/models/{id}/checkpoint", operation_id = "downloadCheckpoint",
    params(ResourceId),
    responses(
        (status = 200, description = "zip", body = inline(super::openapi::Binary), content_type = "application/zip"),
        answers::NotFound,
    ))]
pub(super) async fn download_checkpoint(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<impl IntoResponse, ApiError> {
    let model = find_model(&state, &id).await?;
    let dir = state
        .store
        .artifacts()
        .local_dir(&model.checkpoint_path)
        .await
        .map_err(|e| ApiError::Internal(anyhow::anyhow!("fetching the checkpoint: {e}")))?;
    let bytes = tokio::task::spawn_blocking(move || zip_dir(&dir))
        .await
        .map_err(|e| ApiError::Internal(e.into()))?
        .map_err(|e| ApiError::Internal(e.context("zipping the checkpoint")))?;
    let disposition = format!("attachment; filename=\"model-{id}.zip\"");
    Ok((
        [
            (header::CONTENT_TYPE, "application/zip".to_string()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        bytes,
    ))
}

fn zip_dir(dir: &std::path::Path) -> anyhow::Result<Vec<u8>> {
    use std::io::Write;
    let mut out = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let mut entries: Vec<_> = std::fs::read_dir(dir)?.collect::<Result<_, _>>()?;
    entries.sort_by_key(|e| e.file_name());
    for entry in entries {
        if entry.file_type()?.is_file() {
            let name = entry.file_name().to_string_lossy().to_string();
            out.start_file(name, options)?;
            out.write_all(&std::fs::read(entry.path())?)?;
        }
    }
    Ok(out.finish()?.into_inner())
}
