//! The mapping between a [`Dataset`] and its named arrays (DESIGN.md's table), shared by every
//! array-based format (NPZ, .mat with seakeep names). Reading applies the contract's shapes and the
//! documented defaults for absent optional arrays, then [`validate`](super::validate::validate)s.

use std::collections::BTreeMap;

use super::error::{shape_str, DatasetError, Result};
use super::npy::{ArrayData, NdArray};
use super::validate::validate;
use super::{Dataset, Response, DEFAULT_HS_TZ, DEFAULT_SEED};

/// Named arrays as read from a container, C order.
pub type Arrays = BTreeMap<String, NdArray>;

/// Names the reader knows; anything else in a file is ignored.
pub const KNOWN_ARRAYS: [&str; 11] = [
    "t", "eta", "surge", "heave", "pitch", "tension", "ic", "hs", "tz", "seed", "split",
];

/// The dataset's arrays in the fixed order they are written: t, eta, responses, ic, hs, tz, seed,
/// split (if any). dtypes: t/hs/tz float64, records/ic float32, seed int64, split uint8.
pub fn dataset_to_arrays(ds: &Dataset) -> Vec<(String, NdArray)> {
    let (n, nt) = (ds.len(), ds.nt());
    let array = |name: &str, shape: Vec<usize>, data: ArrayData| {
        (name.to_string(), NdArray { shape, data })
    };
    let mut v = vec![
        array("t", vec![nt], ArrayData::F64(ds.t.clone())),
        array("eta", vec![n, nt], ArrayData::F32(ds.eta.clone())),
    ];
    for (r, a) in &ds.responses {
        v.push(array(r.name(), vec![n, nt], ArrayData::F32(a.clone())));
    }
    v.push(array("ic", vec![n, 6], ArrayData::F32(ds.ic.clone())));
    v.push(array("hs", vec![n], ArrayData::F64(ds.hs.clone())));
    v.push(array("tz", vec![n], ArrayData::F64(ds.tz.clone())));
    v.push(array("seed", vec![n], ArrayData::I64(ds.seed.clone())));
    if let Some(s) = &ds.split {
        v.push(array("split", vec![n], ArrayData::U8(s.clone())));
    }
    v
}

/// Builds and validates a dataset from named arrays. Rules (see the module doc of `validate`):
/// `t` [nt] and `eta` [N, nt] required (a 1-D `eta` of length nt is one record), at least one
/// response [N, nt]; `ic` [N, 6] defaults to zeros, `hs`/`tz` [N] to 0.0 (unknown), `seed` [N]
/// to -1 (unknown), `split` [N] stays absent. Unknown arrays are ignored.
pub fn dataset_from_arrays(mut a: Arrays) -> Result<Dataset> {
    let found = found_list(&a);
    let take = |a: &mut Arrays, name: &str| -> Result<NdArray> {
        a.remove(name).ok_or_else(|| DatasetError::MissingArray {
            name: name.to_string(),
            found: found.clone(),
        })
    };
    let t_arr = take(&mut a, "t")?;
    if t_arr.shape.len() != 1 {
        return Err(shape_err("t", "(nt,)", &t_arr.shape));
    }
    let nt = t_arr.shape[0];
    let t = to_f64("t", t_arr)?;
    if nt < 2 {
        return Err(DatasetError::TimeGrid(format!(
            "needs at least 2 time steps, got {nt}"
        )));
    }
    let eta_arr = take(&mut a, "eta")?;
    let n = match eta_arr.shape.as_slice() {
        [m] if *m == nt => 1,
        [n, m] if *m == nt => *n,
        s => return Err(shape_err("eta", &format!("(N, {nt}) with nt = len(t)"), s)),
    };
    if n == 0 {
        return Err(DatasetError::Invalid(
            "the dataset has no records (N = 0)".into(),
        ));
    }
    let eta = to_f32("eta", eta_arr)?;
    let mut responses = BTreeMap::new();
    for r in Response::ALL {
        if let Some(arr) = a.remove(r.name()) {
            check_records(r.name(), &arr.shape, n, nt)?;
            responses.insert(r, to_f32(r.name(), arr)?);
        }
    }
    if responses.is_empty() {
        return Err(DatasetError::Invalid(format!(
            "no response array: expected at least one of surge, heave, pitch, tension (arrays found: {found})"
        )));
    }
    let ic = match a.remove("ic") {
        Some(arr) => {
            if arr.shape != [n, 6] && !(n == 1 && arr.shape == [6]) {
                return Err(shape_err("ic", &format!("({n}, 6)"), &arr.shape));
            }
            to_f32("ic", arr)?
        }
        None => vec![0.0; n * 6],
    };
    let per_record = |a: &mut Arrays, name: &str| -> Result<Option<NdArray>> {
        match a.remove(name) {
            Some(arr) if arr.shape == [n] => Ok(Some(arr)),
            Some(arr) => Err(shape_err(name, &format!("({n},)"), &arr.shape)),
            None => Ok(None),
        }
    };
    let hs = match per_record(&mut a, "hs")? {
        Some(arr) => to_f64("hs", arr)?,
        None => vec![DEFAULT_HS_TZ; n],
    };
    let tz = match per_record(&mut a, "tz")? {
        Some(arr) => to_f64("tz", arr)?,
        None => vec![DEFAULT_HS_TZ; n],
    };
    let seed = match per_record(&mut a, "seed")? {
        Some(arr) => to_i64("seed", arr)?,
        None => vec![DEFAULT_SEED; n],
    };
    let split = match per_record(&mut a, "split")? {
        Some(arr) => Some(to_split(arr)?),
        None => None,
    };
    let ds = Dataset {
        t,
        eta,
        responses,
        ic,
        hs,
        tz,
        seed,
        split,
    };
    validate(&ds)?;
    Ok(ds)
}

pub(crate) fn found_list(a: &Arrays) -> String {
    if a.is_empty() {
        return "none".into();
    }
    a.iter()
        .map(|(k, v)| format!("{k} {}", shape_str(&v.shape)))
        .collect::<Vec<_>>()
        .join(", ")
}

pub(crate) fn shape_err(array: &str, expected: &str, got: &[usize]) -> DatasetError {
    DatasetError::Shape {
        array: array.to_string(),
        expected: expected.to_string(),
        got: shape_str(got),
    }
}

pub(crate) fn check_records(name: &str, shape: &[usize], n: usize, nt: usize) -> Result<()> {
    let ok = shape == [n, nt] || (n == 1 && shape == [nt]);
    if ok {
        Ok(())
    } else {
        Err(shape_err(name, &format!("({n}, {nt}) like eta"), shape))
    }
}

fn dtype_err(array: &str, data: &ArrayData, expected: &str) -> DatasetError {
    DatasetError::DType {
        array: array.to_string(),
        dtype: data.dtype_name().to_string(),
        expected: expected.to_string(),
    }
}

/// Numeric array → f32 (float64 is rounded; non-finite results are caught by validation).
pub fn to_f32(name: &str, a: NdArray) -> Result<Vec<f32>> {
    Ok(match a.data {
        ArrayData::F32(v) => v,
        ArrayData::F64(v) => v.into_iter().map(|x| x as f32).collect(),
        ArrayData::I64(v) => v.into_iter().map(|x| x as f32).collect(),
        ArrayData::I32(v) => v.into_iter().map(|x| x as f32).collect(),
        ArrayData::U8(v) => v.into_iter().map(f32::from).collect(),
        d @ ArrayData::Bool(_) => return Err(dtype_err(name, &d, "a numeric array")),
    })
}

/// Numeric array → f64.
pub fn to_f64(name: &str, a: NdArray) -> Result<Vec<f64>> {
    Ok(match a.data {
        ArrayData::F32(v) => v.into_iter().map(f64::from).collect(),
        ArrayData::F64(v) => v,
        ArrayData::I64(v) => v.into_iter().map(|x| x as f64).collect(),
        ArrayData::I32(v) => v.into_iter().map(f64::from).collect(),
        ArrayData::U8(v) => v.into_iter().map(f64::from).collect(),
        d @ ArrayData::Bool(_) => return Err(dtype_err(name, &d, "a numeric array")),
    })
}

/// Integer array → i64; floats are accepted when every value is integral (MATLAB stores doubles).
pub fn to_i64(name: &str, a: NdArray) -> Result<Vec<i64>> {
    let from_float = |v: Vec<f64>| -> Result<Vec<i64>> {
        v.into_iter()
            .enumerate()
            .map(|(i, x)| {
                if x.is_finite() && x.fract() == 0.0 && x.abs() < 9.007_199_254_740_992e15 {
                    Ok(x as i64)
                } else {
                    Err(DatasetError::InvalidValue {
                        array: name.to_string(),
                        position: format!("index {i}"),
                        message: format!("{x} is not an integer"),
                    })
                }
            })
            .collect()
    };
    match a.data {
        ArrayData::I64(v) => Ok(v),
        ArrayData::I32(v) => Ok(v.into_iter().map(i64::from).collect()),
        ArrayData::U8(v) => Ok(v.into_iter().map(i64::from).collect()),
        ArrayData::F64(v) => from_float(v),
        ArrayData::F32(v) => from_float(v.into_iter().map(f64::from).collect()),
        d @ ArrayData::Bool(_) => Err(dtype_err(name, &d, "an integer array")),
    }
}

/// `split` → codes; every value must be 0, 1 or 2.
pub fn to_split(a: NdArray) -> Result<Vec<u8>> {
    let v = to_i64("split", a)?;
    v.into_iter()
        .enumerate()
        .map(|(i, x)| match u8::try_from(x) {
            Ok(c) if c <= 2 => Ok(c),
            _ => Err(DatasetError::InvalidValue {
                array: "split".into(),
                position: format!("index {i}"),
                message: format!("split code {x}; expected 0 (train), 1 (validation) or 2 (test)"),
            }),
        })
        .collect()
}
