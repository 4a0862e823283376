//! Datasets over HTTP: list, get, download (the stored NPZ) and delete.

use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::IntoResponse;
use axum::routing::{get, post};
use axum::{Json, Router};
use futures_util::StreamExt;
use serde::Deserialize;
use serde_json::{json, Value};
use tokio::io::AsyncWriteExt;

use super::error::ApiError;
use super::extract::ApiJson;
use super::jobs::submit;
use super::pagination::{Page, PageQuery};
use super::state::AppState;
use crate::dataset::{Format, Response};
use crate::jobs::generate::GenerateJob;
use crate::jobs::ingest;
use crate::sea::SimulateRequest;
use crate::store::datasets::{DatasetRow, DatasetStatus};
use crate::store::jobs::GeneratedDataset;

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/datasets", get(list_datasets).post(upload_dataset))
        .route("/v1/datasets/generate", post(generate_dataset))
        .route("/v1/datasets/{id}", get(get_dataset).delete(delete_dataset))
        .route("/v1/datasets/{id}/download", get(download_dataset))
        .route("/v1/datasets/{id}/records", get(list_records))
        .route("/v1/datasets/{id}/records/{index}", get(get_record))
}

pub fn dataset_view(d: &DatasetRow) -> Value {
    json!({
        "id": d.id,
        "name": d.name,
        "source": d.source,
        "status": d.status,
        "format": d.format,
        "bytes": d.bytes,
        "sha256": d.sha256,
        "summary": d.summary,
        "recipe": d.recipe,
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

#[derive(Debug, Deserialize)]
struct RecordsQuery {
    /// train, validation or test.
    split: Option<String>,
    /// Seed of the drawn split when the dataset carries none (a run's `params.seed`); default 0.
    seed: Option<u64>,
    offset: Option<usize>,
    limit: Option<usize>,
}

const MAX_RECORDS_PAGE: usize = 1000;

/// Reads a ready dataset's stored file and its split codes (its own, or the seeded 80/10/10 split that
/// training with `seed` draws), off the async threads.
pub(super) async fn load_ready(
    state: &AppState,
    id: &str,
    seed: u64,
) -> Result<(crate::dataset::Dataset, Vec<u8>, &'static str), ApiError> {
    let d = find_dataset(state, id).await?;
    let Some(path) = d.path.clone().filter(|_| d.status == DatasetStatus::Ready) else {
        return Err(ApiError::Conflict(format!(
            "dataset {id} is '{}', not ready",
            d.status
        )));
    };
    let artifacts = state.store.artifacts().clone();
    tokio::task::spawn_blocking(move || {
        let ds = crate::jobs::ingest::load(&artifacts, &d)
            .map_err(|e| ApiError::Internal(anyhow::anyhow!("reading {path}: {e}")))?;
        let (codes, source) = match &ds.split {
            Some(s) => (s.clone(), "dataset"),
            None => {
                let idx = crate::operators::split::split_indices(&ds, (0.8, 0.1), seed)
                    .map_err(|e| ApiError::Conflict(e.to_string()))?;
                let mut codes = vec![0u8; ds.len()];
                for (code, rows) in idx.iter().enumerate() {
                    for &r in rows {
                        codes[r as usize] = code as u8;
                    }
                }
                (codes, "seeded")
            }
        };
        Ok((ds, codes, source))
    })
    .await
    .map_err(|e| ApiError::Internal(anyhow::anyhow!("reading dataset: {e}")))?
}

pub(super) const SPLIT_NAMES: [&str; 3] = ["train", "validation", "test"];

/// `GET /v1/datasets/{id}/records`: index, sea state, seed and split of each record, optionally of one
/// split only, `offset`/`limit` paged (limit 1..=1000, default 100).
async fn list_records(
    State(state): State<AppState>,
    Path(id): Path<String>,
    Query(q): Query<RecordsQuery>,
) -> Result<Json<Value>, ApiError> {
    let want = match q.split.as_deref() {
        None => None,
        Some(s) => Some(SPLIT_NAMES.iter().position(|n| *n == s).ok_or_else(|| {
            ApiError::BadRequest(format!(
                "split must be train, validation or test, got '{s}'"
            ))
        })? as u8),
    };
    let limit = q.limit.unwrap_or(100);
    if !(1..=MAX_RECORDS_PAGE).contains(&limit) {
        return Err(ApiError::BadRequest(format!(
            "limit must be between 1 and {MAX_RECORDS_PAGE}, got {limit}"
        )));
    }
    let (ds, codes, source) = load_ready(&state, &id, q.seed.unwrap_or(0)).await?;
    let matching: Vec<usize> = (0..ds.len())
        .filter(|&i| want.is_none_or(|w| codes[i] == w))
        .collect();
    let offset = q.offset.unwrap_or(0);
    let items: Vec<Value> = matching
        .iter()
        .skip(offset)
        .take(limit)
        .map(|&i| {
            json!({"index": i, "hs": ds.hs[i], "tz": ds.tz[i], "seed": ds.seed[i],
                   "split": SPLIT_NAMES[codes[i] as usize]})
        })
        .collect();
    Ok(Json(json!({
        "dataset_id": id,
        "total": matching.len(),
        "offset": offset,
        "split_source": source,
        "items": items,
    })))
}

/// `GET /v1/datasets/{id}/records/{index}`: one record's arrays (eta, every response, initial
/// conditions) with its time grid, sea state and split.
async fn get_record(
    State(state): State<AppState>,
    Path((id, index)): Path<(String, String)>,
    Query(q): Query<RecordsQuery>,
) -> Result<Json<Value>, ApiError> {
    // An index too large for usize is still a well-formed one: of a record that does not exist.
    let i = match index.parse::<usize>() {
        Ok(i) => i,
        Err(_) if !index.is_empty() && index.bytes().all(|b| b.is_ascii_digit()) => usize::MAX,
        Err(_) => {
            return Err(ApiError::BadRequest(format!(
                "record index must be a non-negative integer, got '{index}'"
            )))
        }
    };
    let (ds, codes, source) = load_ready(&state, &id, q.seed.unwrap_or(0)).await?;
    if i >= ds.len() {
        return Err(ApiError::NotFound(format!(
            "dataset {id} has {} records; no record {index}",
            ds.len()
        )));
    }
    let responses: serde_json::Map<String, Value> = ds
        .responses
        .iter()
        .map(|(r, v)| (r.name().to_string(), json!(ds.row(v, i))))
        .collect();
    Ok(Json(json!({
        "dataset_id": id,
        "index": i,
        "hs": ds.hs[i],
        "tz": ds.tz[i],
        "seed": ds.seed[i],
        "split": SPLIT_NAMES[codes[i] as usize],
        "split_source": source,
        "t": ds.t,
        "eta": ds.row(&ds.eta, i),
        "ic": &ds.ic[i * 6..i * 6 + 6],
        "responses": responses,
    })))
}

async fn download_dataset(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<impl IntoResponse, ApiError> {
    let d = find_dataset(&state, &id).await?;
    let Some(path) = d
        .path
        .as_deref()
        .filter(|_| d.status == DatasetStatus::Ready)
    else {
        return Err(ApiError::Conflict(format!(
            "dataset {id} is '{}', not ready to download",
            d.status
        )));
    };
    let stream = state
        .store
        .artifacts()
        .stream(path)
        .await
        .map_err(|e| ApiError::Internal(anyhow::anyhow!("opening dataset file {path}: {e}")))?;
    let body = Body::from_stream(stream);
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
        if let Err(e) = state.store.artifacts().remove(&path).await {
            tracing::warn!(dataset = %id, "cannot remove {path}: {e}");
        }
    }
    Ok(Json(json!({"deleted": id})))
}

#[derive(Debug, Deserialize)]
struct UploadQuery {
    name: Option<String>,
    /// npz, csv, json or mat; detected from the bytes when absent.
    format: Option<String>,
    /// For the paper's .mat layout, which response its `u_*` arrays hold.
    response: Option<String>,
}

pub const MAX_NAME_CHARS: usize = 200;

/// A user-given name: printable, bounded. Names are labels only, never paths; they still may not
/// look like one (a separator, or `.`/`..`), so that no tool downstream ever mistakes one for a path.
/// A `response` query parameter.
pub fn parse_response(text: &str) -> Result<Response, ApiError> {
    Response::parse(text).ok_or_else(|| {
        ApiError::BadRequest(format!(
            "response must be one of surge, heave, pitch, tension; got '{text}'"
        ))
    })
}

pub fn check_name(name: &str) -> Result<String, ApiError> {
    let name = name.trim();
    let chars = name.chars().count();
    if name.is_empty() || chars > MAX_NAME_CHARS {
        return Err(ApiError::BadRequest(format!(
            "name must be 1 to {MAX_NAME_CHARS} characters, got {chars}"
        )));
    }
    if name.chars().any(char::is_control) {
        return Err(ApiError::BadRequest(
            "name must not contain control characters".into(),
        ));
    }
    if name.contains(['/', '\\']) || name == "." || name == ".." {
        return Err(ApiError::BadRequest(format!(
            "name must not contain '/' or '\\\\' nor be '.' or '..' (it is a label, not a path), got '{name}'"
        )));
    }
    Ok(name.to_string())
}

/// `POST /v1/datasets`: the file is the raw request body (`curl --data-binary @file.npz`), streamed to
/// a temporary file, decoded, validated, stored as NPZ and recorded. Nothing is left behind on error.
async fn upload_dataset(
    State(state): State<AppState>,
    Query(q): Query<UploadQuery>,
    headers: HeaderMap,
    body: Body,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    if let Some(ct) = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
    {
        // `curl --data-binary @file` labels the raw body application/x-www-form-urlencoded; the
        // format is read from the bytes, so only a multipart form (`curl -F`) is refused.
        if ct.starts_with("multipart/") {
            return Err(ApiError::UnsupportedMediaType(
                "send the dataset file as the raw request body (curl --data-binary @file.npz), not as a multipart form".into(),
            ));
        }
    }
    let format = match q.format.as_deref() {
        None => None,
        Some(f) => Some(Format::from_extension(f).ok_or_else(|| {
            ApiError::BadRequest(format!(
                "format must be one of npz, csv, json, mat; got '{f}'"
            ))
        })?),
    };
    let mat_response = q.response.as_deref().map(parse_response).transpose()?;
    let id = uuid::Uuid::now_v7().to_string();
    let name = check_name(q.name.as_deref().unwrap_or(&format!("upload-{}", &id[..8])))?;
    let artifacts = state.store.artifacts().clone();
    let max = state.config.max_upload_bytes;
    let tmp = ingest::tmp_upload_path(&artifacts);
    let result = async {
        stream_to_file(body, &tmp, max).await?;
        let (tmp2, dir2, id2) = (tmp.clone(), artifacts.clone(), id.clone());
        let (format, written) = tokio::task::spawn_blocking(move || {
            let (ds, format) = ingest::decode_upload(&tmp2, format, mat_response, max)?;
            let written = ingest::write_canonical(&dir2, &id2, &ds, format)?;
            Ok::<_, ingest::IngestError>((format, written))
        })
        .await
        .map_err(|e| ApiError::Internal(e.into()))??;
        Ok::<_, ApiError>(ingest::record_upload(&state.store, &id, &name, format, written).await?)
    }
    .await;
    let _ = tokio::fs::remove_file(&tmp).await;
    let row = result?;
    Ok((StatusCode::CREATED, Json(dataset_view(&row))))
}

async fn stream_to_file(body: Body, path: &std::path::Path, max: u64) -> Result<u64, ApiError> {
    let io = |e: std::io::Error| {
        ApiError::Internal(anyhow::anyhow!("writing upload {}: {e}", path.display()))
    };
    let mut file = tokio::fs::File::create(path).await.map_err(io)?;
    let mut stream = body.into_data_stream();
    let mut total = 0u64;
    while let Some(chunk) = stream.next().await {
        let chunk = chunk
            .map_err(|e| ApiError::BadRequest(format!("reading the request body failed: {e}")))?;
        total += chunk.len() as u64;
        if total > max {
            return Err(ApiError::PayloadTooLarge(format!(
                "dataset upload is larger than the limit of {max} bytes (--max-upload-bytes)"
            )));
        }
        file.write_all(&chunk).await.map_err(io)?;
    }
    if total == 0 {
        return Err(ApiError::BadRequest(
            "the request body is empty: send the dataset file as the body".into(),
        ));
    }
    file.flush().await.map_err(io)?;
    Ok(total)
}

/// `POST /v1/datasets/generate`: the simulator's request (`sea_states` or `case`, `initial`, `seed`,
/// `spectrum`, `split`) plus an optional `name`. Validated now; simulated by a worker. 202 with the job
/// and the id of the dataset it will produce.
async fn generate_dataset(
    State(state): State<AppState>,
    headers: HeaderMap,
    ApiJson(mut body): ApiJson<Value>,
) -> Result<(StatusCode, Json<Value>), ApiError> {
    let client_body = body.clone();
    let Some(object) = body.as_object_mut() else {
        return Err(ApiError::Unprocessable(
            "the body must be a JSON object".into(),
        ));
    };
    let name = match object.remove("name") {
        None => None,
        Some(Value::String(s)) => Some(check_name(&s)?),
        Some(other) => {
            return Err(ApiError::Unprocessable(format!(
                "name must be a string, got {other}"
            )))
        }
    };
    // the error names the field's path (options.mooring, sea_states[0].hs, ...)
    let simulation: SimulateRequest = serde_path_to_error::deserialize(body)
        .map_err(|e| ApiError::Unprocessable(format!("invalid simulation request: {e}")))?;
    let records = crate::sea::planned_records(&simulation)
        .map_err(|e| ApiError::Unprocessable(e.to_string()))?;
    let max_records = state.config.max_generate_records;
    if records > max_records {
        return Err(ApiError::Unprocessable(format!(
            "{records} records requested; this server generates at most {max_records} per job \
             (--max-generate-records)"
        )));
    }
    let dataset_id = uuid::Uuid::now_v7().to_string();
    let name = name.unwrap_or_else(|| format!("generated-{}", &dataset_id[..8]));
    let job = GenerateJob {
        dataset_id: dataset_id.clone(),
        name: name.clone(),
        simulation,
    };
    let request = serde_json::to_value(&job).map_err(|e| ApiError::Internal(e.into()))?;
    let generated = GeneratedDataset {
        dataset_id: &dataset_id,
        name: &name,
    };
    let (status, job) = submit(
        &state,
        crate::store::jobs::JobKind::Generate,
        &request,
        &client_body,
        &headers,
        Some(&dataset_id),
        Some(&generated),
    )
    .await?;
    let dataset_id = job.dataset_id.clone();
    Ok((
        status,
        Json(json!({"job": job, "dataset_id": dataset_id, "records": records})),
    ))
}
