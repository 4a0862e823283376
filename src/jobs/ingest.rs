//! Dataset ingestion: an uploaded file (already streamed to a local temporary file) is decoded,
//! validated, re-written as the canonical NPZ `datasets/<id>.npz` of the artifacts and recorded in the
//! store. On any failure the temporary and partial files are removed and no row is written.
//! The stored summary also holds each response's predictability (`operators::predictability`), computed
//! once here, on both the upload and the generate path.

use std::path::{Path, PathBuf};

use bytes::Bytes;

use serde_json::Value;

use crate::dataset::{
    self, summarize, Compression, Dataset, DatasetError, Format, ReadOptions, Response,
};
use crate::store::artifacts::{ArtifactError, Artifacts};
use crate::store::datasets::{DatasetRow, ReadyDataset};
use crate::store::{Store, StoreError};

pub use crate::store::artifacts::{DATASETS_DIR, TMP_DIR};

#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("{0}")]
    Io(String),
    #[error(transparent)]
    Artifact(#[from] ArtifactError),
}

/// Where a dataset's canonical NPZ lives, relative to the artifacts' root.
pub fn dataset_rel_path(id: &str) -> String {
    format!("{DATASETS_DIR}/{id}.npz")
}

/// Writes `ds` as the canonical NPZ of dataset `id` (atomically) and returns what the store records.
/// `source_format` is the format the user sent.
pub fn write_canonical(
    artifacts: &Artifacts,
    id: &str,
    ds: &Dataset,
    source_format: Format,
) -> Result<(String, i64, String, Value), IngestError> {
    write_canonical_with(artifacts, id, ds, source_format, None)
}

/// [`write_canonical`] for a generated dataset: `simulator` (the simulator's provenance JSON) goes into
/// the NPZ (array `simulator`) and the summary (field `simulator`).
pub fn write_canonical_with(
    artifacts: &Artifacts,
    id: &str,
    ds: &Dataset,
    source_format: Format,
    simulator: Option<&Value>,
) -> Result<(String, i64, String, Value), IngestError> {
    let text = simulator.map(|v| v.to_string());
    let attributes: Vec<(&str, &str)> = text
        .as_deref()
        .map(|t| vec![(dataset::SIMULATOR_ARRAY, t)])
        .unwrap_or_default();
    let bytes = dataset::npz_bytes_with_attributes(ds, Compression::Stored, &attributes)?;
    let summary = summarize(ds, &bytes);
    let rel = dataset_rel_path(id);
    let size = bytes.len() as i64;
    artifacts.put_blocking(&rel, Bytes::from(bytes))?;
    let mut summary_json =
        serde_json::to_value(&summary).map_err(|e| IngestError::Io(e.to_string()))?;
    summary_json["source_format"] = Value::from(source_format.name());
    if let Some(sim) = simulator {
        summary_json["simulator"] = sim.clone();
    }
    summary_json["predictability"] = predictability_json(ds);
    Ok((rel, size, summary.sha256.clone(), summary_json))
}

/// Decodes the uploaded file at `tmp_file`, stores it as dataset `id` named `name`. Blocking (decoding
/// and writing); the caller runs it off the async runtime and removes `tmp_file` afterwards.
pub fn decode_upload(
    tmp_file: &Path,
    format: Option<Format>,
    mat_response: Option<Response>,
    max_bytes: u64,
) -> Result<(Dataset, Format), IngestError> {
    let opts = ReadOptions {
        limits: dataset::Limits {
            max_bytes,
            ..Default::default()
        },
        mat_response,
    };
    let bytes =
        std::fs::read(tmp_file).map_err(|e| IngestError::Io(format!("reading upload: {e}")))?;
    let format = match format {
        Some(f) => f,
        None => Format::detect(&bytes, None)?,
    };
    let ds = dataset::read_bytes_with(&bytes, format, &opts)?;
    Ok((ds, format))
}

/// Per response present, `operators::predictability` as JSON, or `{"error": "..."}` when the dataset
/// is too small for it (non-finite numbers become null).
pub fn predictability_json(ds: &Dataset) -> Value {
    let responses: Vec<Response> = ds.responses.keys().copied().collect();
    let results: Vec<Result<_, String>> =
        match crate::operators::linear::predictability_of(ds, &responses) {
            Ok(each) => each
                .into_iter()
                .map(|r| r.map_err(|e| e.to_string()))
                .collect(),
            Err(e) => responses.iter().map(|_| Err(e.to_string())).collect(),
        };
    let mut out = serde_json::Map::new();
    for (response, result) in responses.iter().zip(results) {
        let v = match result {
            Ok(p) => serde_json::to_value(&p).unwrap_or(Value::Null),
            Err(e) => serde_json::json!({ "error": e }),
        };
        out.insert(response.name().to_string(), v);
    }
    Value::Object(out)
}

/// Records an uploaded dataset whose canonical file has been written; removes the file if the insert fails.
pub async fn record_upload(
    store: &Store,
    id: &str,
    name: &str,
    format: Format,
    written: (String, i64, String, Value),
) -> Result<DatasetRow, IngestError> {
    let (rel, bytes, sha, summary) = written;
    let ready = ReadyDataset {
        format: format.name(),
        path: &rel,
        bytes,
        sha256: &sha,
        summary: &summary,
    };
    match store.insert_ready_dataset(id, name, &ready).await {
        Ok(row) => Ok(row),
        Err(e) => {
            if let Err(e) = store.artifacts().remove(&rel).await {
                tracing::warn!(dataset = id, "cannot remove {rel}: {e}");
            }
            Err(e.into())
        }
    }
}

/// A fresh local temporary path for an upload.
pub fn tmp_upload_path(artifacts: &Artifacts) -> PathBuf {
    artifacts
        .scratch_dir()
        .join(format!("upload-{}.part", uuid::Uuid::new_v4().simple()))
}

/// Loads a stored dataset by its row.
pub fn load(artifacts: &Artifacts, row: &DatasetRow) -> Result<Dataset, IngestError> {
    let rel = row.path.as_deref().ok_or_else(|| {
        IngestError::Io(format!(
            "dataset {} has no file (status '{}')",
            row.id, row.status
        ))
    })?;
    let bytes = artifacts.get_blocking(rel)?;
    let extension = Path::new(rel).extension().and_then(|e| e.to_str());
    Ok(dataset::read_bytes_auto(
        &bytes,
        extension,
        &ReadOptions::default(),
    )?)
}
