//! Datasets over HTTP: list, get, download (the stored NPZ) and delete.

use std::collections::BTreeMap;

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

use super::error::{ApiError, ErrorBody};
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
        (status = 400, description = "Malformed request (unparsable JSON, bad query parameter)", body = ErrorBody),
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
    state
        .store
        .dataset(id)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("no dataset with id '{id}'")))
}

/// A dataset
#[utoipa::path(get, path = "/v1/datasets/{id}", operation_id = "getDataset",
    params(ResourceId),
    responses(
        (status = 200, description = "Dataset", body = DatasetView),
        (status = 404, description = "Unknown id", body = ErrorBody),
    ))]
pub(super) async fn get_dataset(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
) -> Result<Json<DatasetView>, ApiError> {
    Ok(Json(DatasetView::from(&find_dataset(&state, &id).await?)))
}

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(super) struct RecordsQuery {
    /// Only this split
    #[param(value_type = Option<SplitName>, inline)]
    split: Option<String>,
    /// Seed of the drawn split when the dataset has none (a run's params.seed); default 0
    #[param(value_type = Option<SplitSeed>, inline)]
    seed: Option<u64>,
    /// Skip this many
    offset: Option<usize>,
    /// Page size (1..1000, default 100)
    #[param(minimum = 1, maximum = 1000)]
    limit: Option<usize>,
}

fn split_name() -> utoipa::openapi::Object {
    super::openapi::string_enum(SPLIT_NAMES).build()
}

/// `split_name` as a type, for a parameter (`schema_with` there would drop its description).
pub(super) struct SplitName;

impl utoipa::PartialSchema for SplitName {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::Schema> {
        split_name().into()
    }
}

impl ToSchema for SplitName {}

/// A split's seed, any u64: a non-negative integer without utoipa's `int64` format, which would
/// put 2^63 and above out of range although the handler takes them.
pub(super) struct SplitSeed;

impl utoipa::PartialSchema for SplitSeed {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::Schema> {
        ObjectBuilder::new()
            .schema_type(Type::Integer)
            .minimum(Some(0))
            .build()
            .into()
    }
}

impl ToSchema for SplitSeed {}

fn split_source() -> utoipa::openapi::Object {
    super::openapi::string_enum(["dataset", "seeded"]).build()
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

/// A page of a dataset's record index.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = RecordIndex)]
pub struct RecordIndexView {
    pub dataset_id: String,
    /// Records matching the split filter
    pub total: usize,
    pub offset: usize,
    /// The dataset's own split array, or the seeded 80/10/10 split training draws with `seed`
    #[schema(schema_with = split_source_described)]
    pub split_source: &'static str,
    #[schema(inline)]
    pub items: Vec<RecordEntry>,
}

fn split_source_described() -> utoipa::openapi::Object {
    super::openapi::string_enum(["dataset", "seeded"])
        .description(Some(
            "The dataset's own split array, or the seeded 80/10/10 split training draws with `seed`",
        ))
        .build()
}

/// One record of the index: its sea state, seed and split.
#[derive(Debug, Serialize, ToSchema)]
pub struct RecordEntry {
    pub index: usize,
    pub hs: f64,
    pub tz: f64,
    pub seed: i64,
    #[schema(schema_with = split_name)]
    pub split: &'static str,
}

/// Index of a dataset's records: sea state, seed and split
///
/// Optionally of one split only, `offset`/`limit` paged (limit 1..=1000, default 100).
#[utoipa::path(get, path = "/v1/datasets/{id}/records", operation_id = "listRecords",
    params(ResourceId, RecordsQuery),
    responses(
        (status = 200, description = "Records", body = RecordIndexView),
        (status = 400, description = "Bad split or limit", body = ErrorBody),
        (status = 404, description = "Unknown dataset", body = ErrorBody),
        (status = 409, description = "Dataset not ready", body = ErrorBody),
    ))]
pub(super) async fn list_records(
    State(state): State<AppState>,
    Path(ResourceId { id }): Path<ResourceId>,
    Query(q): Query<RecordsQuery>,
) -> Result<Json<RecordIndexView>, ApiError> {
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
    let items = matching
        .iter()
        .skip(offset)
        .take(limit)
        .map(|&i| RecordEntry {
            index: i,
            hs: ds.hs[i],
            tz: ds.tz[i],
            seed: ds.seed[i],
            split: SPLIT_NAMES[codes[i] as usize],
        })
        .collect();
    Ok(Json(RecordIndexView {
        dataset_id: id,
        total: matching.len(),
        offset,
        split_source: source,
        items,
    }))
}

/// The path of one record.
#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Path)]
pub(super) struct RecordPath {
    /// Resource id
    id: String,
    /// Record index
    // Text, parsed by the handler: its message names the index, and one past usize is still a 404.
    #[param(value_type = u64, minimum = 0)]
    index: String,
}

/// One record's arrays, its time grid, sea state and split.
#[derive(Debug, Serialize, ToSchema)]
#[schema(as = Record)]
pub struct RecordView {
    pub dataset_id: String,
    pub index: usize,
    /// m
    pub hs: f64,
    /// s
    pub tz: f64,
    pub seed: i64,
    #[schema(schema_with = split_name)]
    pub split: &'static str,
    #[schema(schema_with = split_source)]
    pub split_source: &'static str,
    /// s
    pub t: Vec<f64>,
    /// Wave elevation, m
    pub eta: Vec<f32>,
    /// surge, heave, pitch (m, m, deg) and their rates at t = 0
    #[schema(min_items = 6, max_items = 6)]
    pub ic: Vec<f32>,
    /// Each response present: heave/surge m, pitch deg, tension kN
    pub responses: BTreeMap<&'static str, Vec<f32>>,
}

/// One record's arrays: eta, responses, initial conditions
///
/// With its time grid, sea state and split.
#[utoipa::path(get, path = "/v1/datasets/{id}/records/{index}", operation_id = "getRecord",
    params(RecordPath,
        // The handler shares RecordsQuery with listRecords but reads only its seed.
        ("seed" = inline(Option<SplitSeed>), Query, description = "Seed of the drawn split when the dataset has none (a run's params.seed); default 0"),
    ),
    responses(
        (status = 200, description = "Record", body = RecordView),
        (status = 400, description = "Bad index", body = ErrorBody),
        (status = 404, description = "Unknown dataset or index", body = ErrorBody),
        (status = 409, description = "Dataset not ready", body = ErrorBody),
    ))]
pub(super) async fn get_record(
    State(state): State<AppState>,
    Path(RecordPath { id, index }): Path<RecordPath>,
    Query(q): Query<RecordsQuery>,
) -> Result<Json<RecordView>, ApiError> {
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
    let responses = ds
        .responses
        .iter()
        .map(|(r, v)| (r.name(), ds.row(v, i).to_vec()))
        .collect();
    Ok(Json(RecordView {
        dataset_id: id,
        index: i,
        hs: ds.hs[i],
        tz: ds.tz[i],
        seed: ds.seed[i],
        split: SPLIT_NAMES[codes[i] as usize],
        split_source: source,
        eta: ds.row(&ds.eta, i).to_vec(),
        ic: ds.ic[i * 6..i * 6 + 6].to_vec(),
        t: ds.t,
        responses,
    }))
}

/// The stored NPZ
#[utoipa::path(get, path = "/v1/datasets/{id}/download", operation_id = "downloadDataset",
    params(ResourceId),
    responses(
        (status = 200, description = "NPZ bytes", body = inline(Binary), content_type = "application/octet-stream"),
        (status = 404, description = "Unknown id", body = ErrorBody),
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
        (status = 401, description = "Missing or wrong bearer token", body = ErrorBody),
        (status = 404, description = "Unknown id", body = ErrorBody),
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
        return Err(ApiError::NotFound(format!("no dataset with id '{id}'")));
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
        (status = 400, description = "Malformed request (unparsable JSON, bad query parameter)", body = ErrorBody),
        (status = 401, description = "Missing or wrong bearer token", body = ErrorBody),
        (status = 413, description = "Body larger than the configured limit", body = ErrorBody),
        (status = 415, description = "Wrong content type or unrecognised file format", body = ErrorBody),
        (status = 422, description = "Well-formed but invalid content", body = ErrorBody),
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
// GenerateRequest schema that describes both is still hand-written.
#[utoipa::path(post, path = "/v1/datasets/generate", operation_id = "generateDataset",
    params(("Idempotency-Key" = Option<String>, Header, max_length = 200, nullable = false)),
    request_body(content = inline(GenerateRequestSchema)),
    security(("bearer" = [])),
    responses(
        (status = 200, description = "The job first submitted with this Idempotency-Key", body = inline(GenerateAccepted)),
        (status = 202, description = "Queued", body = inline(GenerateAccepted)),
        (status = 400, description = "Malformed request (unparsable JSON, bad query parameter)", body = ErrorBody),
        (status = 401, description = "Missing or wrong bearer token", body = ErrorBody),
        (status = 409, description = "State conflict", body = ErrorBody),
        (status = 413, description = "Body larger than the configured limit", body = ErrorBody),
        (status = 415, description = "Wrong content type or unrecognised file format", body = ErrorBody),
        (status = 422, description = "Well-formed but invalid content", body = ErrorBody),
        (status = 429, description = "The job queue is full (--max-queued-jobs); retry after the Retry-After seconds. Nothing was enqueued.", body = ErrorBody,
            headers(("Retry-After" = i64))),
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
