//! Prediction inputs and outputs. An input holds only wave records `eta` [N, nt] (a 1-D `eta` is
//! one record), optionally the time grid `t` [nt] and initial conditions `ic` [N, 6]; it comes as
//! NPZ, .mat (seakeep names) or JSON `{"eta": [[...], ...], "t": [...], "ic": [[...6], ...]}`
//! (`t` and `ic` optional, unknown keys refused). The output is an NPZ holding `t` [nt] float64
//! and the predicted response, named after it (`heave`, ...), [N, nt] float32.

use std::path::Path;

use serde::Deserialize;

use super::arrays::{found_list, shape_err, to_f32, to_f64, Arrays};
use super::error::{malformed, DatasetError, Result};
use super::npy::{ArrayData, NdArray};
use super::validate::{check_finite_rows, check_time_grid};
use super::{atomic, mat, npz, Format, Limits, Response};

/// Wave records to predict from. `eta` is row-major [n, nt]; `ic`, when given, [n, 6].
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionInput {
    pub t: Option<Vec<f64>>,
    pub eta: Vec<f32>,
    pub n: usize,
    pub nt: usize,
    pub ic: Option<Vec<f32>>,
}

impl PredictionInput {
    /// Checks shapes, finiteness and (if present) the time grid; `nt ≥ 2`, `n ≥ 1`.
    pub fn validate(&self) -> Result<()> {
        if self.n == 0 {
            return Err(DatasetError::Invalid("no input records (N = 0)".into()));
        }
        if self.nt < 2 {
            return Err(DatasetError::Invalid(format!(
                "records need at least 2 time steps, got {}",
                self.nt
            )));
        }
        if self.eta.len() != self.n * self.nt {
            return Err(shape_err(
                "eta",
                &format!("({}, {})", self.n, self.nt),
                &[self.eta.len()],
            ));
        }
        check_finite_rows("eta", &self.eta, self.nt)?;
        if let Some(t) = &self.t {
            if t.len() != self.nt {
                return Err(shape_err(
                    "t",
                    &format!("({},) like eta's rows", self.nt),
                    &[t.len()],
                ));
            }
            check_time_grid(t)?;
        }
        if let Some(ic) = &self.ic {
            if ic.len() != self.n * 6 {
                return Err(shape_err("ic", &format!("({}, 6)", self.n), &[ic.len()]));
            }
            check_finite_rows("ic", ic, 6)?;
        }
        Ok(())
    }

    fn from_arrays(mut a: Arrays) -> Result<PredictionInput> {
        let found = found_list(&a);
        let eta = a.remove("eta").ok_or(DatasetError::MissingArray {
            name: "eta".into(),
            found,
        })?;
        let (n, nt) = match eta.shape.as_slice() {
            [nt] => (1, *nt),
            [n, nt] => (*n, *nt),
            s => return Err(shape_err("eta", "(N, nt) or (nt,)", s)),
        };
        let eta = to_f32("eta", eta)?;
        let t = match a.remove("t") {
            Some(t) if t.shape.len() == 1 => Some(to_f64("t", t)?),
            Some(t) => return Err(shape_err("t", &format!("({nt},)"), &t.shape)),
            None => None,
        };
        let ic = match a.remove("ic") {
            Some(ic) if ic.shape == [n, 6] || (n == 1 && ic.shape == [6]) => {
                Some(to_f32("ic", ic)?)
            }
            Some(ic) => return Err(shape_err("ic", &format!("({n}, 6)"), &ic.shape)),
            None => None,
        };
        let p = PredictionInput { t, eta, n, nt, ic };
        p.validate()?;
        Ok(p)
    }
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Records {
    Many(Vec<Vec<f32>>),
    One(Vec<f32>),
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonInput {
    #[serde(default)]
    t: Option<Vec<f64>>,
    eta: Records,
    #[serde(default)]
    ic: Option<Records>,
}

fn records_array(name: &str, r: Records) -> Result<NdArray> {
    match r {
        Records::One(v) => NdArray::f32(vec![v.len()], v),
        Records::Many(rows) => {
            let w = rows.first().map_or(0, Vec::len);
            super::json::rows_to_array(name, rows, w, "as row 0")
        }
    }
}

/// Reads prediction inputs from NPZ, .mat or JSON bytes (detected by magic bytes).
pub fn read_inputs(bytes: &[u8], limits: &Limits) -> Result<PredictionInput> {
    if bytes.len() as u64 > limits.max_bytes {
        return Err(DatasetError::TooLarge {
            what: "prediction input".into(),
            needed: bytes.len() as u64,
            limit: limits.max_bytes,
        });
    }
    let arrays = match Format::detect(bytes, None)? {
        Format::Npz => npz::read_npz_arrays(bytes, limits)?,
        Format::Mat => mat::squeeze_vectors(mat::read_mat_arrays(bytes, limits)?),
        Format::Json => {
            let j: JsonInput = serde_json::from_slice(bytes)
                .map_err(|e| malformed("json", format!("prediction input: {e}")))?;
            let mut a = Arrays::new();
            if let Some(t) = j.t {
                a.insert("t".into(), NdArray::f64(vec![t.len()], t)?);
            }
            a.insert("eta".into(), records_array("eta", j.eta)?);
            if let Some(ic) = j.ic {
                a.insert("ic".into(), records_array("ic", ic)?);
            }
            a
        }
        Format::Csv => {
            return Err(DatasetError::UnknownFormat(
                "prediction inputs are read from NPZ, .mat or JSON, not CSV".into(),
            ))
        }
    };
    PredictionInput::from_arrays(arrays)
}

/// [`read_inputs`] from a file.
pub fn read_inputs_path(path: impl AsRef<Path>, limits: &Limits) -> Result<PredictionInput> {
    let bytes = super::read_file_bounded(path.as_ref(), limits.max_bytes)?;
    read_inputs(&bytes, limits)
}

/// The NPZ bytes of predictions: `t` [nt] and, per predicted response, `<response>` [N, nt] with
/// N = its values / nt (one array for a single-response model, one per output of a multi-response one).
pub fn write_predictions_bytes(t: &[f64], predictions: &[(Response, &[f32])]) -> Result<Vec<u8>> {
    let nt = t.len();
    let t_arr = NdArray::new(vec![nt], ArrayData::F64(t.to_vec()))?;
    let mut arrays = vec![("t", t_arr)];
    for (response, pred) in predictions {
        if nt == 0 || !pred.len().is_multiple_of(nt) || pred.is_empty() {
            return Err(DatasetError::Shape {
                array: response.name().into(),
                expected: format!("a whole number of records of nt = {nt} steps"),
                got: format!("{} values", pred.len()),
            });
        }
        let p = NdArray::new(vec![pred.len() / nt, nt], ArrayData::F32(pred.to_vec()))?;
        arrays.push((response.name(), p));
    }
    let refs: Vec<(&str, &NdArray)> = arrays.iter().map(|(n, a)| (*n, a)).collect();
    npz::write_npz_arrays(&refs, npz::Compression::Stored)
}

/// Writes predictions (see [`write_predictions_bytes`]) atomically to `path`.
pub fn write_predictions(
    path: impl AsRef<Path>,
    t: &[f64],
    predictions: &[(Response, &[f32])],
) -> Result<()> {
    let bytes = write_predictions_bytes(t, predictions)?;
    atomic::write_atomic(path.as_ref(), &bytes)
}
