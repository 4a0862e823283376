//! Registered models over HTTP: list, get, delete, and download of the checkpoint directory as a zip.
//! A model's `responses` lists what it answers for (several for a multi-response model; `response` is
//! the first), and `?response=X` lists every model that answers for X.

use axum::extract::{Path, Query, State};
use axum::http::header;
use axum::response::IntoResponse;
use axum::routing::get;
use axum::{Json, Router};
use serde::Deserialize;
use serde_json::{json, Value};

use super::error::ApiError;
use super::pagination::{Page, PageQuery};
use super::state::AppState;
use crate::store::models::ModelRow;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/models", get(list_models))
        .route("/v1/models/{id}", get(get_model).delete(delete_model))
        .route("/v1/models/{id}/checkpoint", get(download_checkpoint))
}

pub fn model_view(m: &ModelRow) -> Value {
    json!({
        "id": m.id,
        "name": m.name,
        "kind": m.kind,
        "response": m.response,
        "responses": m.responses(),
        "run_id": m.run_id,
        "dataset_id": m.dataset_id,
        "varying_ic": m.varying_ic,
        "nt": m.nt,
        "dt": m.dt,
        "metrics": m.metrics,
        "created_at": m.created_at,
    })
}

#[derive(Debug, Deserialize)]
struct ModelListQuery {
    response: Option<String>,
    kind: Option<String>,
    #[serde(flatten)]
    page: PageQuery,
}

async fn list_models(
    State(state): State<AppState>,
    Query(q): Query<ModelListQuery>,
) -> Result<Json<Page<Value>>, ApiError> {
    // A filter the document lists values for refuses any other (an empty page would hide the typo).
    if let Some(r) = q.response.as_deref() {
        super::datasets::parse_response(r)?;
    }
    if let Some(k) = q.kind.as_deref() {
        if !crate::operators::KINDS.contains(&k) {
            return Err(ApiError::BadRequest(format!(
                "kind must be one of {:?}, got '{k}'",
                crate::operators::KINDS
            )));
        }
    }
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
    let items = rows.iter().map(model_view).collect();
    Ok(Json(Page::new(items, limit, |m: &Value| {
        m["id"].as_str().unwrap_or_default().to_string()
    })))
}

pub(super) async fn find_model(state: &AppState, id: &str) -> Result<ModelRow, ApiError> {
    state
        .store
        .model(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no model with id '{id}'")))
}

async fn get_model(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    Ok(Json(model_view(&find_model(&state, &id).await?)))
}

async fn delete_model(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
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
        .ok_or_else(|| ApiError::NotFound(format!("no model with id '{id}'")))?;
    state.inference.evict(&id);
    if let Err(e) = state.store.artifacts().remove(&model.checkpoint_path).await {
        tracing::warn!(model = %id, "cannot remove checkpoint {}: {e}", model.checkpoint_path);
    }
    Ok(Json(json!({"deleted": id})))
}

/// The checkpoint directory (weights, spec, normaliser) zipped; unzip it and `seakeep predict --model DIR`.
async fn download_checkpoint(
    State(state): State<AppState>,
    Path(id): Path<String>,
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
