//! The JSON layout of a dataset: one object with the DESIGN.md array names, records as arrays of
//! rows (row = record, column = time step), e.g. from Python
//! `json.dump({k: v.tolist() for k, v in np.load("d.npz").items()}, f)`:
//!
//! ```json
//! {
//!   "t":     [0.0, 0.2, 0.4],
//!   "eta":   [[0.1, 0.3, -0.2], [0.0, 0.1, 0.2]],
//!   "heave": [[0.01, 0.02, 0.0], [0.0, 0.0, 0.01]],
//!   "ic":    [[0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]],
//!   "hs": [5.5, 5.5], "tz": [13.5, 13.5], "seed": [1, 2], "split": [0, 2]
//! }
//! ```
//!
//! Required: `t`, `eta` and at least one of `surge`, `heave`, `pitch`, `tension`. Optional with
//! the defaults of [`validate`](super::validate): `ic`, `hs`, `tz`, `seed`, `split`. Unknown keys
//! are refused (a misspelt `"hieve"` is an error, not silently dropped). JSON has no NaN/inf, so
//! such values cannot appear; `null` in a number array is a parse error naming line and column.
//! Written numbers use the shortest representation that reads back to the same float32/float64.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::arrays::{dataset_from_arrays, Arrays};
use super::error::{malformed, DatasetError, Result};
use super::npy::{ArrayData, NdArray};
use super::validate::validate;
use super::{Dataset, Response};

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonDataset {
    t: Vec<f64>,
    eta: Vec<Vec<f32>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    surge: Option<Vec<Vec<f32>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    heave: Option<Vec<Vec<f32>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pitch: Option<Vec<Vec<f32>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tension: Option<Vec<Vec<f32>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    ic: Option<Vec<Vec<f32>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    hs: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    tz: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    seed: Option<Vec<i64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    split: Option<Vec<i64>>,
}

/// Rows of equal length `width` → a [rows, width] array; the error names the first bad row.
pub(super) fn rows_to_array(
    name: &str,
    rows: Vec<Vec<f32>>,
    width: usize,
    what: &str,
) -> Result<NdArray> {
    if let Some((i, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != width) {
        return Err(DatasetError::Shape {
            array: name.into(),
            expected: format!("rows of {width} values ({what})"),
            got: format!("row {i} with {} values", r.len()),
        });
    }
    let n = rows.len();
    NdArray::f32(vec![n, width], rows.into_iter().flatten().collect())
}

/// Reads the JSON layout (module doc) into a validated dataset.
pub fn read_json(bytes: &[u8]) -> Result<Dataset> {
    let j: JsonDataset =
        serde_json::from_slice(bytes).map_err(|e| malformed("json", e.to_string()))?;
    let nt = j.t.len();
    let mut a = Arrays::new();
    a.insert("t".into(), NdArray::f64(vec![nt], j.t)?);
    a.insert(
        "eta".into(),
        rows_to_array("eta", j.eta, nt, "nt = len(t)")?,
    );
    for (r, v) in [
        (Response::Surge, j.surge),
        (Response::Heave, j.heave),
        (Response::Pitch, j.pitch),
        (Response::Tension, j.tension),
    ] {
        if let Some(rows) = v {
            a.insert(
                r.name().into(),
                rows_to_array(r.name(), rows, nt, "nt = len(t)")?,
            );
        }
    }
    if let Some(rows) = j.ic {
        a.insert(
            "ic".into(),
            rows_to_array("ic", rows, 6, "6 initial conditions")?,
        );
    }
    for (name, v) in [("hs", j.hs), ("tz", j.tz)] {
        if let Some(v) = v {
            a.insert(name.into(), NdArray::f64(vec![v.len()], v)?);
        }
    }
    if let Some(v) = j.seed {
        a.insert(
            "seed".into(),
            NdArray::new(vec![v.len()], ArrayData::I64(v))?,
        );
    }
    if let Some(v) = j.split {
        a.insert(
            "split".into(),
            NdArray::new(vec![v.len()], ArrayData::I64(v))?,
        );
    }
    dataset_from_arrays(a)
}

/// The JSON layout of a validated dataset (all arrays written, `split` only if present).
pub fn to_json(ds: &Dataset) -> Result<Vec<u8>> {
    validate(ds)?;
    let rows =
        |a: &[f32], w: usize| -> Vec<Vec<f32>> { a.chunks(w).map(<[f32]>::to_vec).collect() };
    let nt = ds.nt();
    let resp: BTreeMap<Response, Vec<Vec<f32>>> = ds
        .responses
        .iter()
        .map(|(r, a)| (*r, rows(a, nt)))
        .collect();
    let mut resp = resp;
    let j = JsonDataset {
        t: ds.t.clone(),
        eta: rows(&ds.eta, nt),
        surge: resp.remove(&Response::Surge),
        heave: resp.remove(&Response::Heave),
        pitch: resp.remove(&Response::Pitch),
        tension: resp.remove(&Response::Tension),
        ic: Some(rows(&ds.ic, 6)),
        hs: Some(ds.hs.clone()),
        tz: Some(ds.tz.clone()),
        seed: Some(ds.seed.clone()),
        split: ds
            .split
            .as_ref()
            .map(|s| s.iter().map(|&c| i64::from(c)).collect()),
    };
    serde_json::to_vec(&j).map_err(|e| DatasetError::Invalid(format!("cannot write JSON: {e}")))
}
