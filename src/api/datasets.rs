//! Datasets over HTTP: list, get, download (the stored NPZ) and delete.

use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::header;
use axum::response::IntoResponse;
use axum::routing::get;
use axum::{Json, Router};
use serde_json::{json, Value};

use super::error::ApiError;
use super::pagination::{Page, PageQuery};
use super::state::AppState;
use crate::store::datasets::DatasetRow;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/datasets", get(list_datasets))
        .route("/v1/datasets/{id}", get(get_dataset).delete(delete_dataset))
        .route("/v1/datasets/{id}/download", get(download_dataset))
}

pub fn dataset_view(d: &DatasetRow) -> Value {
    let parse = |t: &Option<String>| {
        t.as_deref()
            .and_then(|s| serde_json::from_str::<Value>(s).ok())
    };
    json!({
        "id": d.id,
        "name": d.name,
        "source": d.source,
        "status": d.status,
        "format": d.format,
        "bytes": d.bytes,
        "sha256": d.sha256,
        "summary": parse(&d.summary),
        "recipe": parse(&d.recipe),
        "job_id": d.job_id,
        "error": d.error,
        "created_at": d.created_at,
    })
}

async fn list_datasets(
    State(state): State<AppState>,
    Query(q): Query<PageQuery>,
) -> Result<Json<Page<Value>>, ApiError> {
    let limit = q.limit()?;
    let rows = state.store.datasets(limit, q.before.as_deref()).await?;
    let items = rows.iter().map(dataset_view).collect();
    Ok(Json(Page::new(items, limit, |d: &Value| {
        d["id"].as_str().unwrap_or_default().to_string()
    })))
}

pub(super) async fn find_dataset(state: &AppState, id: &str) -> Result<DatasetRow, ApiError> {
    state
        .store
        .dataset(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no dataset with id '{id}'")))
}

async fn get_dataset(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    Ok(Json(dataset_view(&find_dataset(&state, &id).await?)))
}

async fn download_dataset(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<impl IntoResponse, ApiError> {
    let d = find_dataset(&state, &id).await?;
    let Some(path) = d.path.as_deref().filter(|_| d.status == "ready") else {
        return Err(ApiError::Conflict(format!(
            "dataset {id} is '{}', not ready to download",
            d.status
        )));
    };
    let file = tokio::fs::File::open(state.store.data_dir().join(path))
        .await
        .map_err(|e| ApiError::Internal(anyhow::anyhow!("opening dataset file {path}: {e}")))?;
    let body = Body::from_stream(tokio_util::io::ReaderStream::new(file));
    let disposition = format!("attachment; filename=\"dataset-{id}.npz\"");
    Ok((
        [
            (header::CONTENT_TYPE, "application/octet-stream".to_string()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        body,
    ))
}

async fn delete_dataset(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Value>, ApiError> {
    find_dataset(&state, &id).await?;
    let active = state.store.active_jobs_using_dataset(&id).await?;
    if active > 0 {
        return Err(ApiError::Conflict(format!(
            "dataset {id} is used by {active} queued or running job(s); cancel them or wait before deleting it"
        )));
    }
    let Some(d) = state.store.delete_dataset(&id).await? else {
        return Err(ApiError::NotFound(format!("no dataset with id '{id}'")));
    };
    if let Some(path) = d.path {
        if let Err(e) = tokio::fs::remove_file(state.store.data_dir().join(&path)).await {
            if e.kind() != std::io::ErrorKind::NotFound {
                tracing::warn!(dataset = %id, "cannot remove {path}: {e}");
            }
        }
    }
    Ok(Json(json!({"deleted": id})))
}
