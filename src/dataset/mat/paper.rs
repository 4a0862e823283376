//! The paper's `data.mat` layout (f_*/u_*/x_*) ↔ a seakeep dataset; see the module doc of `mat`.

use std::collections::BTreeMap;

use super::super::arrays::{found_list, shape_err, to_f32, Arrays};
use super::super::error::{DatasetError, Result};
use super::super::npy::NdArray;
use super::super::validate::{validate, TIME_GRID_RTOL};
use super::super::{Dataset, Response, DEFAULT_HS_TZ, DEFAULT_SEED};
use super::write::write_mat;
use super::*;

/// Maps the paper's `f_*`/`u_*`/`x_*` arrays to a dataset (module doc of `mat`).
pub fn paper_to_dataset(mut a: Arrays, response: Response) -> Result<Dataset> {
    let found = found_list(&a);
    let mut t: Option<Vec<f64>> = None;
    let mut nt: Option<usize> = None;
    let (mut eta, mut resp, mut split) = (Vec::new(), Vec::new(), Vec::new());
    for (suffix, code) in PAPER_SPLITS {
        let (fname, uname, xname) = (
            format!("f_{suffix}"),
            format!("u_{suffix}"),
            format!("x_{suffix}"),
        );
        let (f, u) = match (a.remove(&fname), a.remove(&uname)) {
            (None, None) => continue,
            (Some(f), Some(u)) => (f, u),
            (f, _) => {
                return Err(DatasetError::MissingArray {
                    name: if f.is_none() { fname } else { uname },
                    found,
                })
            }
        };
        let (rows, cols) = match f.shape.as_slice() {
            [r, c] => (*r, *c),
            s => return Err(shape_err(&fname, "(N, nt): one sample per row", s)),
        };
        if let Some(nt) = nt {
            if cols != nt {
                return Err(shape_err(
                    &fname,
                    &format!("({rows}, {nt}) like the other splits"),
                    &f.shape,
                ));
            }
        }
        nt = Some(cols);
        if u.shape != f.shape {
            return Err(shape_err(
                &uname,
                &format!("({rows}, {cols}) like {fname}"),
                &u.shape,
            ));
        }
        if let Some(x) = a.remove(&xname) {
            let grid = paper_grid(&xname, &x, cols)?;
            match &t {
                None => t = Some(grid),
                Some(t0) => {
                    let dt = t0.get(1).copied().unwrap_or(1.0);
                    if let Some(i) =
                        (0..cols).find(|&i| (t0[i] - grid[i]).abs() > TIME_GRID_RTOL * dt)
                    {
                        return Err(DatasetError::TimeGrid(format!(
                            "{xname} differs from the other splits' grid at index {i}"
                        )));
                    }
                }
            }
        }
        eta.extend(to_f32(&fname, f)?);
        resp.extend(to_f32(&uname, u)?);
        split.extend(std::iter::repeat_n(code, rows));
    }
    let Some(nt) = nt else {
        return Err(DatasetError::MissingArray {
            name: "f_train".into(),
            found,
        });
    };
    let n = split.len();
    let ds = Dataset {
        t: t.unwrap_or_else(|| (0..nt).map(|i| i as f64 * PAPER_DT).collect()),
        eta,
        responses: BTreeMap::from([(response, resp)]),
        ic: vec![0.0; n * 6],
        hs: vec![DEFAULT_HS_TZ; n],
        tz: vec![DEFAULT_HS_TZ; n],
        seed: vec![DEFAULT_SEED; n],
        split: Some(split),
    };
    validate(&ds)?;
    Ok(ds)
}

fn paper_grid(name: &str, x: &NdArray, nt: usize) -> Result<Vec<f64>> {
    let v = super::super::arrays::to_f64(name, x.clone())?;
    let grid: Vec<f64> = match x.shape.as_slice() {
        [r, c] if *r == nt && *c >= 1 => (0..nt).map(|i| v[i * c]).collect(),
        [r, c] if *c == nt && *r >= 1 => v[..nt].to_vec(),
        [k] if *k == nt => v,
        s => {
            return Err(shape_err(
                name,
                &format!("({nt}, k) or (k, {nt}) time grid"),
                s,
            ))
        }
    };
    let x0 = grid.first().copied().unwrap_or(0.0);
    Ok(grid.into_iter().map(|x| x - x0).collect())
}

/// A validated dataset with a `split` as the paper's layout: `f_s`, `u_s` [n_s, nt] single and
/// `x_s` [nt, 1] double for s in train, vali, test (empty splits give [0, nt] matrices).
pub fn dataset_to_paper_mat(ds: &Dataset, response: Response, compress: bool) -> Result<Vec<u8>> {
    validate(ds)?;
    let split = ds
        .split
        .as_ref()
        .ok_or_else(|| DatasetError::Invalid("the paper layout needs a split".into()))?;
    let u = ds.responses.get(&response).ok_or_else(|| {
        DatasetError::Invalid(format!("the dataset has no `{}` response", response.name()))
    })?;
    let nt = ds.nt();
    let x = NdArray::f64(vec![nt, 1], ds.t.clone())?;
    let mut vars: Vec<(String, NdArray)> = Vec::new();
    for (suffix, code) in PAPER_SPLITS {
        let rows: Vec<usize> = (0..ds.len()).filter(|&i| split[i] == code).collect();
        let pick = |a: &[f32]| -> Vec<f32> {
            rows.iter()
                .flat_map(|&i| ds.row(a, i).iter().copied())
                .collect()
        };
        vars.push((
            format!("f_{suffix}"),
            NdArray::f32(vec![rows.len(), nt], pick(&ds.eta))?,
        ));
        vars.push((
            format!("u_{suffix}"),
            NdArray::f32(vec![rows.len(), nt], pick(u))?,
        ));
        vars.push((format!("x_{suffix}"), x.clone()));
    }
    let refs: Vec<(&str, &NdArray)> = vars.iter().map(|(n, a)| (n.as_str(), a)).collect();
    write_mat(&refs, compress)
}
