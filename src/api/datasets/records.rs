//! A dataset's records: `GET /v1/datasets/{id}/records` (the index: sea state, seed and split of each,
//! filtered by split and paged) and `GET /v1/datasets/{id}/records/{index}` (one record's arrays).
//! A dataset without a split array gets the seeded 80/10/10 split that training with `seed` draws.

use std::collections::BTreeMap;

use axum::extract::{Path, Query, State};
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::openapi::schema::{ObjectBuilder, Type};
use utoipa::{IntoParams, ToSchema};

use super::find_dataset;
use crate::api::error::{ApiError, ErrorBody};
use crate::api::openapi::ResourceId;
use crate::api::state::AppState;
use crate::store::datasets::DatasetStatus;

#[derive(Debug, Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub(in crate::api) struct RecordsQuery {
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
    crate::api::openapi::string_enum(SPLIT_NAMES).build()
}

/// `split_name` as a type, for a parameter (`schema_with` there would drop its description).
pub(in crate::api) struct SplitName;

impl utoipa::PartialSchema for SplitName {
    fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::Schema> {
        split_name().into()
    }
}

impl ToSchema for SplitName {}

/// A split's seed, any u64: a non-negative integer without utoipa's `int64` format, which would
/// put 2^63 and above out of range although the handler takes them.
pub(in crate::api) struct SplitSeed;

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
    crate::api::openapi::string_enum(["dataset", "seeded"]).build()
}

const MAX_RECORDS_PAGE: usize = 1000;

/// Reads a ready dataset's stored file and its split codes (its own, or the seeded 80/10/10 split that
/// training with `seed` draws), off the async threads.
pub(in crate::api) async fn load_ready(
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

pub(in crate::api) const SPLIT_NAMES: [&str; 3] = ["train", "validation", "test"];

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
    crate::api::openapi::string_enum(["dataset", "seeded"])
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
pub(in crate::api) async fn list_records(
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
pub(in crate::api) struct RecordPath {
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
pub(in crate::api) async fn get_record(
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
