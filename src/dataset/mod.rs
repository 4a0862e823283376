//! Datasets of wave and response records: the file formats (NPZ, MATLAB .mat level 5, JSON, CSV),
//! their validation against DESIGN.md's contract, train/validation/test splits, prediction
//! inputs/outputs, and the summary the server records about an upload.
//!
//! Every reader returns a validated [`Dataset`] (rules and defaults in [`validate`]); every writer
//! validates first. Decoding is bounded by [`Limits`], so hostile sizes are refused before allocating.

mod types;
pub use types::*;

pub mod arrays;
pub mod atomic;
pub mod csv;
pub mod error;
pub mod inputs;
pub mod json;
pub mod mat;
pub mod npy;
pub mod npz;
pub mod split;
pub mod summary;
pub mod validate;

use std::path::Path;

pub use error::DatasetError;
use error::Result;
pub use inputs::{
    read_inputs, read_inputs_path, write_predictions, write_predictions_bytes, PredictionInput,
};
pub use npy::{ArrayData, NdArray};
pub use npz::{read_npz_arrays, write_npz_arrays, Compression};
pub use split::{assign_splits, select_rows, select_split, SplitFractions};
pub use summary::{summarize, DatasetSummary, SeaStateCount};
pub use validate::{check_time_grid, validate, TIME_GRID_RTOL};

/// `hs` and `tz` of records whose sea state is unknown (absent arrays in an upload).
pub const DEFAULT_HS_TZ: f64 = 0.0;
/// `seed` of records whose RNG seed is unknown.
pub const DEFAULT_SEED: i64 = -1;

/// Bounds on what a reader will decode. Checked before allocating.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Total decoded bytes over all arrays (and the largest input accepted).
    pub max_bytes: u64,
    /// Most members of an NPZ archive or variables of a .mat file.
    pub max_entries: usize,
}

impl Default for Limits {
    /// 4 GiB: the paper's full data set (14,600 records × 1000 steps, five float64 arrays) is
    /// about 0.6 GB, so this leaves room while refusing absurd claims.
    fn default() -> Self {
        Limits {
            max_bytes: 4 << 30,
            max_entries: 64,
        }
    }
}

/// The file formats a dataset can be read from and written to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Npz,
    Mat,
    Json,
    Csv,
}

impl Format {
    pub fn name(self) -> &'static str {
        match self {
            Format::Npz => "npz",
            Format::Mat => "mat",
            Format::Json => "json",
            Format::Csv => "csv",
        }
    }

    /// The format a file extension names (case-insensitive, without the dot; `txt` is CSV).
    pub fn from_extension(ext: &str) -> Option<Format> {
        match ext.to_ascii_lowercase().as_str() {
            "npz" => Some(Format::Npz),
            "mat" => Some(Format::Mat),
            "json" => Some(Format::Json),
            "csv" | "txt" => Some(Format::Csv),
            _ => None,
        }
    }

    /// Detects the format: magic bytes first (zip `PK\x03\x04` → NPZ, `MATLAB ` header or HDF5
    /// → .mat, `{` after optional whitespace/BOM → JSON), then the extension, then UTF-8 text → CSV.
    pub fn detect(bytes: &[u8], extension: Option<&str>) -> Result<Format> {
        if bytes.starts_with(b"PK\x03\x04") || bytes.starts_with(b"PK\x05\x06") {
            return Ok(Format::Npz);
        }
        if bytes.starts_with(b"MATLAB ") || bytes.starts_with(b"\x89HDF") {
            return Ok(Format::Mat);
        }
        if bytes.starts_with(b"\x93NUMPY") {
            return Err(DatasetError::UnknownFormat(
                "a single .npy array; a dataset holds several arrays: save it with numpy.savez"
                    .into(),
            ));
        }
        let text = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
        if text.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{') {
            return Ok(Format::Json);
        }
        if let Some(f) = extension.and_then(Format::from_extension) {
            return Ok(f);
        }
        if bytes.is_empty() {
            return Err(DatasetError::UnknownFormat("the input is empty".into()));
        }
        if std::str::from_utf8(text).is_ok() {
            return Ok(Format::Csv);
        }
        Err(DatasetError::UnknownFormat(
            "binary data that is neither NPZ (zip) nor MATLAB .mat; expected npz, mat, json or csv"
                .into(),
        ))
    }
}

/// Options of the readers.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ReadOptions {
    pub limits: Limits,
    /// Which response the `u_*` arrays of a paper-layout .mat file hold (the file does not say).
    pub mat_response: Option<Response>,
}

/// Reads a dataset from bytes in the given format with default [`ReadOptions`].
pub fn read_bytes(bytes: &[u8], format: Format) -> Result<Dataset> {
    read_bytes_with(bytes, format, &ReadOptions::default())
}

/// Reads a dataset from bytes in the given format.
pub fn read_bytes_with(bytes: &[u8], format: Format, opts: &ReadOptions) -> Result<Dataset> {
    if bytes.len() as u64 > opts.limits.max_bytes {
        return Err(DatasetError::TooLarge {
            what: format!("{} input", format.name()),
            needed: bytes.len() as u64,
            limit: opts.limits.max_bytes,
        });
    }
    match format {
        Format::Npz => arrays::dataset_from_arrays(read_npz_arrays(bytes, &opts.limits)?),
        Format::Mat => mat::read_mat(bytes, opts.mat_response, &opts.limits),
        Format::Json => json::read_json(bytes),
        Format::Csv => csv::read_csv(bytes),
    }
}

/// Reads bytes whose format is detected with [`Format::detect`] (`extension` may help).
pub fn read_bytes_auto(
    bytes: &[u8],
    extension: Option<&str>,
    opts: &ReadOptions,
) -> Result<Dataset> {
    read_bytes_with(bytes, Format::detect(bytes, extension)?, opts)
}

/// Reads a dataset file, detecting its format, with default [`ReadOptions`].
pub fn read_path(path: impl AsRef<Path>) -> Result<Dataset> {
    read_path_with(path, &ReadOptions::default())
}

/// Reads a dataset file, detecting its format from its magic bytes and extension.
pub fn read_path_with(path: impl AsRef<Path>, opts: &ReadOptions) -> Result<Dataset> {
    let path = path.as_ref();
    let bytes = read_file_bounded(path, opts.limits.max_bytes)?;
    let ext = path.extension().and_then(|e| e.to_str());
    read_bytes_auto(&bytes, ext, opts)
}

pub(crate) fn read_file_bounded(path: &Path, max_bytes: u64) -> Result<Vec<u8>> {
    let io = |source| DatasetError::Io {
        action: "read",
        path: path.display().to_string(),
        source,
    };
    let len = std::fs::metadata(path).map_err(io)?.len();
    if len > max_bytes {
        return Err(DatasetError::TooLarge {
            what: format!("file {}", path.display()),
            needed: len,
            limit: max_bytes,
        });
    }
    std::fs::read(path).map_err(io)
}

/// Serialises a validated dataset: NPZ (stored), .mat (seakeep array names, compressed), JSON
/// or CSV (layouts in [`json`] and [`csv`]).
pub fn to_bytes(ds: &Dataset, format: Format) -> Result<Vec<u8>> {
    validate(ds)?;
    match format {
        Format::Npz => npz_bytes(ds, Compression::Stored),
        Format::Mat => mat::dataset_to_mat(ds, true),
        Format::Json => json::to_json(ds),
        Format::Csv => Ok(csv::to_csv(ds)?.into_bytes()),
    }
}

/// The NPZ bytes of a validated dataset (deterministic: same dataset, same bytes).
pub fn npz_bytes(ds: &Dataset, compression: Compression) -> Result<Vec<u8>> {
    validate(ds)?;
    let arrays = arrays::dataset_to_arrays(ds);
    let refs: Vec<(&str, &NdArray)> = arrays.iter().map(|(n, a)| (n.as_str(), a)).collect();
    write_npz_arrays(&refs, compression)
}

/// Name of the NPZ member that records the simulator of a generated dataset: its provenance JSON as
/// UTF-8 bytes (uint8), read in Python with `json.loads(np.load(f)["simulator"].tobytes())`.
pub const SIMULATOR_ARRAY: &str = "simulator";

/// The NPZ bytes of a validated dataset plus text attributes, each stored as a uint8 array of its UTF-8
/// bytes (readers of the dataset ignore arrays they do not know).
pub fn npz_bytes_with_attributes(
    ds: &Dataset,
    compression: Compression,
    attributes: &[(&str, &str)],
) -> Result<Vec<u8>> {
    validate(ds)?;
    let mut arrays = arrays::dataset_to_arrays(ds);
    for (name, text) in attributes {
        let bytes = text.as_bytes().to_vec();
        arrays.push((
            name.to_string(),
            NdArray::new(vec![bytes.len()], ArrayData::U8(bytes))?,
        ));
    }
    let refs: Vec<(&str, &NdArray)> = arrays.iter().map(|(n, a)| (n.as_str(), a)).collect();
    write_npz_arrays(&refs, compression)
}

/// A text attribute written by [`npz_bytes_with_attributes`], if the NPZ has it.
pub fn npz_attribute(bytes: &[u8], name: &str) -> Option<String> {
    let arrays = read_npz_arrays(bytes, &Limits::default()).ok()?;
    match &arrays.get(name)?.data {
        ArrayData::U8(b) => String::from_utf8(b.clone()).ok(),
        _ => None,
    }
}

/// Writes `ds` as an uncompressed NPZ, atomically (temp file in the same directory, fsync,
/// rename): on any error nothing is left at `path` and an existing file there is untouched.
pub fn write_npz(ds: &Dataset, path: impl AsRef<Path>) -> Result<()> {
    write_npz_with(ds, path, Compression::Stored)
}

/// [`write_npz`] with a choice of compression.
pub fn write_npz_with(
    ds: &Dataset,
    path: impl AsRef<Path>,
    compression: Compression,
) -> Result<()> {
    let bytes = npz_bytes(ds, compression)?;
    atomic::write_atomic(path.as_ref(), &bytes)
}

/// Writes `ds` in `format`, atomically (see [`write_npz`]).
pub fn write_path(ds: &Dataset, path: impl AsRef<Path>, format: Format) -> Result<()> {
    let bytes = to_bytes(ds, format)?;
    atomic::write_atomic(path.as_ref(), &bytes)
}
