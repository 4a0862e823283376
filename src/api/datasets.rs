//! Datasets over HTTP: list, get, download (the stored NPZ) and delete.

use axum::body::Body;
use axum::extract::{Path, Query, State};
use axum::http::{header, HeaderMap, StatusCode};
use axum::response::IntoResponse;
use axum::routing::{get, post};
use axum::{Json, Router};
use futures_util::StreamExt;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use tokio::io::AsyncWriteExt;
use utoipa::openapi::schema::{ObjectBuilder, OneOfBuilder, SchemaType, Type};
use utoipa::{IntoParams, ToSchema};

use super::error::{answers, ApiError, ErrorBody, OrNotFound};
use super::extract::ApiJson;
use super::jobs::{submit, JobView};
use super::models::Deleted;
use super::openapi::{Binary, GenerateRequestSchema, NameSchema, ResourceId};
use super::pagination::{Page, PageQuery};
use super::state::AppState;
use crate::dataset::{Format, Response};
use crate::jobs::generate::GenerateJob;
use crate::jobs::ingest;
use crate::sea::SimulateRequest;
use crate::store::datasets::{DatasetRow, DatasetStatus};
use crate::store::jobs::GeneratedDataset;

mod records;

pub(super) use records::{get_record, list_records, load_ready, SPLIT_NAMES};
// utoipa's path types, for `openapi::Generated`.
pub(super) use records::{__path_get_record, __path_list_records};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/v1/datasets", get(list_datasets).post(upload_dataset))
        .route("/v1/datasets/generate", post(generate_dataset))
        .route("/v1/datasets/{id}", get(get_dataset).delete(delete_dataset))
        .route("/v1/datasets/{id}/download", get(download_dataset))
        .route("/v1/datasets/{id}/records", get(list_records))
        .route("/v1/datasets/{id}/records/{index}", get(get_record))
}

/// A stored dataset (or one a generation job is making).
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = Dataset)]
pub struct DatasetView {
    pub id: String,
    pub name: String,
    #[schema(schema_with = dataset_source)]
    pub source: String,
    #[schema(schema_with = dataset_status)]
    pub status: DatasetStatus,
    pub format: Option<String>,
    pub bytes: Option<i64>,
    pub sha256: Option<String>,
    #[schema(schema_with = dataset_summary)]
    pub summary: Option<Value>,
    #[schema(value_type = Option<Object>)]
    pub recipe: Option<Value>,
    pub job_id: Option<String>,
    pub error: Option<String>,
    pub created_at: String,
}

/// The `source` the store writes: `upload` for an upload, `generated` for a generation job's.
fn dataset_source() -> utoipa::openapi::Object {
    super::openapi::string_enum(["upload", "generated"]).build()
}

fn dataset_status() -> utoipa::openapi::Object {
    super::openapi::string_enum(DatasetStatus::ALL.iter().map(|s| s.as_str())).build()
}

/// A dataset's summary (`dataset::summary`), free-form but for `predictability`: per response
/// present, a Predictability or the `{error}` that kept it from being computed.
fn dataset_summary() -> utoipa::openapi::Object {
    let predictability = Response::ALL.iter().fold(
        ObjectBuilder::new()
            .schema_type(Type::Object)
            .description(Some("one entry per response present")),
        |o, r| {
            let failed = ObjectBuilder::new()
                .schema_type(Type::Object)
                .required("error")
                .property("error", ObjectBuilder::new().schema_type(Type::String));
            o.property(
                r.name(),
                OneOfBuilder::new()
                    .item(super::openapi::handwritten_ref("Predictability"))
                    .item(failed),
            )
        },
    );
    ObjectBuilder::new()
        .schema_type(SchemaType::from_iter([Type::Object, Type::Null]))
        .description(Some(
            "n, nt, dt, duration_s, responses, nonzero_ic, sea_states, split_counts, sha256, file_bytes, \
             source_format, predictability (per response: a Predictability, or {error}); for generated \
             datasets also simulator (name, revision, version, platform, options: the SimOptions used) \
             and simulation_seconds",
        ))
        .property("predictability", predictability)
        .build()
}

impl From<&DatasetRow> for DatasetView {
    fn from(d: &DatasetRow) -> DatasetView {
        DatasetView {
            id: d.id.clone(),
            name: d.name.clone(),
            source: d.source.clone(),
            status: d.status,
            format: d.format.clone(),
            bytes: d.bytes,
            sha256: d.sha256.clone(),
            summary: d.summary.as_ref().map(|s| s.0.clone()),
            recipe: d.recipe.as_ref().map(|r| r.0.clone()),
            job_id: d.job_id.clone(),
            error: d.error.clone(),
            created_at: d.created_at.clone(),
        }
    }
}

/// List datasets, newest first
#[utoipa::path(get, path = "/v1/datasets", operation_id = "listDatasets",
    params(PageQuery),
    responses(
        (status = 200, description = "A page of datasets", body = inline(Page<DatasetView>)),
        answers::BadRequest,
    ))]
pub(super) async fn list_datasets(
    State(state): State<AppState>,
    Query(q): Query<PageQuery>,
) -> Result<Json<Page<DatasetView>>, ApiError> {
    let limit = q.limit()?;
    let rows = state.store.datasets(limit, q.before.as_deref()).await?;
    let items = rows.iter().map(DatasetView::from).collect();
    Ok(Json(Page::new(items, limit, |d: &DatasetView| {
        d.id.clone()
    })))
}

pub(super) async fn find_dataset(state: &AppState, id: &str) -> Result<DatasetRow, ApiError> {
    state.store.dataset(id).await?.or_not_found("dataset", id)
}

/// A dataset
#[utoipa::path(get, path = "/v1/datasets/{id}", operation_id = "getDataset",
    params(ResourceId),
    responses(
        (status = 200, description = "Dataset", body = DatasetView),
        answers::NotFound,
    ))]
pub(super) async fn get_dataset(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Json<DatasetView>, ApiError> {
    Ok(Json(DatasetView::from(&find_dataset(&state, &id).await?)))
}

/// The stored NPZ
#[utoipa::path(get, path = "/v1/datasets/{id}/download", operation_id = "downloadDataset",
    params(ResourceId),
    responses(
        (status = 200, description = "NPZ bytes", body = inline(Binary), content_type = "application/octet-stream"),
        answers::NotFound,
        (status = 409, description = "State conflict", body = ErrorBody),
    ))]
pub(super) async fn download_dataset(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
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

/// Delete a dataset and its file
#[utoipa::path(delete, path = "/v1/datasets/{id}", operation_id = "deleteDataset",
    params(ResourceId),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "Deleted", body = inline(Deleted)),
        answers::Unauthorized,
        answers::NotFound,
        (status = 409, description = "State conflict", body = ErrorBody),
    ))]
pub(super) async fn delete_dataset(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Json<Deleted>, ApiError> {
    find_dataset(&state, &id).await?;
    let active = state.store.active_jobs_using_dataset(&id).await?;
    if active > 0 {
        return Err(ApiError::Conflict(format!(
            "dataset {id} is used by {active} queued or running job(s); cancel them or wait before deleting it"
        )));
    }
    let Some(d) = state.store.delete_dataset(&id).await? else {
        return Err(ApiError::no("dataset", &id));
    };
    if let Some(path) = d.path {
        if let Err(e) = state.store.artifacts().remove(&path).await {
            tracing::warn!(dataset = %id, "cannot remove {path}: {e}");
        }
    }
    Ok(Json(Deleted { deleted: id }))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct UploadQuery {
    /// Default upload-<first 8 characters of the id>
    #[param(value_type = Option<NameSchema>, inline)]
    name: Option<String>,
    // npz, csv, json or mat; detected from the bytes when absent.
    #[param(schema_with = upload_format)]
    format: Option<String>,
    /// For the paper's .mat layout
    // which response its `u_*` arrays hold.
    #[param(value_type = Option<Response>)]
    response: Option<String>,
}

/// The formats `Format::from_extension` takes by their own names (it also takes `txt` for csv).
fn upload_format() -> utoipa::openapi::Object {
    super::openapi::string_enum(
        [Format::Npz, Format::Csv, Format::Json, Format::Mat].map(Format::name),
    )
    .build()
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

/// Upload a dataset file as the raw body
///
/// curl --data-binary @file.npz (any content type but a multipart form, 415; curl's default application/x-www-form-urlencoded included: the format is read from the bytes). NPZ, CSV, JSON or MATLAB .mat (v5; the paper's f_/u_/x_ layout needs ?response=). Streamed to disk, validated, stored as NPZ. Nothing is kept on error.
// The file is streamed to a temporary file, decoded, validated, stored as NPZ and recorded.
#[utoipa::path(post, path = "/v1/datasets", operation_id = "uploadDataset",
    params(UploadQuery),
    request_body(content = inline(Binary), content_type = "application/octet-stream"),
    security(("bearer" = [])),
    responses(
        (status = 201, description = "Stored", body = DatasetView),
        answers::JsonBody,
        answers::Unauthorized,
    ))]
pub(super) async fn upload_dataset(
    State(state): State<AppState>,
    Query(q): Query<UploadQuery>,
    headers: HeaderMap,
    body: Body,
) -> Result<(StatusCode, Json<DatasetView>), ApiError> {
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
    Ok((StatusCode::CREATED, Json(DatasetView::from(&row))))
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

/// What a generation request answers: the job and the dataset it will produce.
#[derive(Debug, Serialize, ToSchema)]
pub struct GenerateAccepted {
    pub job: JobView,
    // The job's: a generation job always names its dataset, an idempotent replay included.
    #[schema(value_type = String)]
    pub dataset_id: Option<String>,
    pub records: usize,
}

/// Simulate sea states (or a paper case) as a job
// The simulator's request (`sea_states` or `case`, `initial`, `seed`, `spectrum`, `split`, `options`)
// plus an optional `name`, validated now and simulated by a worker. The body stays a Value parsed
// here: `name` is taken out before `sea::SimulateRequest` (a core type) reads the rest, and the
// GenerateRequest schema that describes both is hand-written (tests/openapi.rs holds it to the
// type's fields).
#[utoipa::path(post, path = "/v1/datasets/generate", operation_id = "generateDataset",
    params(super::jobs::IdempotencyKey),
    request_body(content = inline(GenerateRequestSchema)),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "The job first submitted with this Idempotency-Key", body = inline(GenerateAccepted)),
        (status = 202, description = "Queued", body = inline(GenerateAccepted)),
        answers::Enqueueing,
        (status = 409, description = "State conflict", body = ErrorBody),
    ))]
pub(super) async fn generate_dataset(
    State(state): State<AppState>,
    headers: HeaderMap,
    ApiJson(mut body): ApiJson<Value>,
) -> Result<(StatusCode, Json<GenerateAccepted>), ApiError> {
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
        Json(GenerateAccepted {
            job,
            dataset_id,
            records,
        }),
    ))
}
