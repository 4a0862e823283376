//! Validation of a [`Dataset`] against the contract of DESIGN.md. Every reader ends here, and the
//! writers call it first, so nothing invalid is ever written. The rules:
//!
//! * N ≥ 1 records and nt ≥ 2 time steps; at least one response present.
//! * Lengths: `eta` and every response N·nt, `ic` N·6, `hs`/`tz`/`seed` N, `split` N if present.
//! * Every float (t, eta, responses, ic, hs, tz) finite; the error names the array and the
//!   0-based row and column (or index) of the first offender.
//! * `t` is a uniform grid starting at 0: with dt = (t[nt-1] − t[0])/(nt-1) > 0, |t[0]| and every
//!   |t[i] − i·dt| ≤ [`TIME_GRID_RTOL`]·dt (0.1 % of a step, so float32-stored grids and
//!   `numpy.arange` accumulation pass while a skipped or repeated sample does not).
//! * `split` codes are 0 (train), 1 (validation) or 2 (test).
//! * `hs`, `tz` ≥ 0 (0 means unknown); `seed` any integer (−1 means unknown).
//!
//! Defaults for absent optional arrays (applied by the readers): `ic` zeros, `hs`/`tz` 0.0,
//! `seed` −1, `split` absent (training then draws one: `split::assign_splits`).

use super::error::{DatasetError, Result};
use super::Dataset;

/// Relative tolerance (fraction of dt) of the uniform-grid check.
pub const TIME_GRID_RTOL: f64 = 1e-3;

/// Checks every rule of the module doc.
pub fn validate(ds: &Dataset) -> Result<()> {
    let (n, nt) = (ds.len(), ds.nt());
    if n == 0 {
        return Err(DatasetError::Invalid(
            "the dataset has no records (N = 0)".into(),
        ));
    }
    check_time_grid(&ds.t)?;
    if ds.responses.is_empty() {
        return Err(DatasetError::Invalid(
            "no response: expected at least one of surge, heave, pitch, tension".into(),
        ));
    }
    let records = n
        .checked_mul(nt)
        .ok_or_else(|| DatasetError::Invalid("N·nt overflows".into()))?;
    check_len("eta", ds.eta.len(), records, &format!("N·nt = {n}·{nt}"))?;
    check_finite_rows("eta", &ds.eta, nt)?;
    for (r, a) in &ds.responses {
        check_len(r.name(), a.len(), records, &format!("N·nt = {n}·{nt}"))?;
        check_finite_rows(r.name(), a, nt)?;
    }
    check_len("ic", ds.ic.len(), n * 6, &format!("N·6 = {n}·6"))?;
    check_finite_rows("ic", &ds.ic, 6)?;
    for (name, v) in [("hs", &ds.hs), ("tz", &ds.tz)] {
        check_len(name, v.len(), n, &format!("N = {n}"))?;
        for (i, &x) in v.iter().enumerate() {
            if !x.is_finite() {
                return Err(DatasetError::NonFinite {
                    array: name.into(),
                    position: format!("index {i}"),
                    value: x.to_string(),
                });
            }
            if x < 0.0 {
                return Err(DatasetError::InvalidValue {
                    array: name.into(),
                    position: format!("index {i}"),
                    message: format!("{x} is negative (use 0 for unknown)"),
                });
            }
        }
    }
    check_len("seed", ds.seed.len(), n, &format!("N = {n}"))?;
    if let Some(s) = &ds.split {
        check_len("split", s.len(), n, &format!("N = {n}"))?;
        if let Some((i, &c)) = s.iter().enumerate().find(|(_, &c)| c > 2) {
            return Err(DatasetError::InvalidValue {
                array: "split".into(),
                position: format!("index {i}"),
                message: format!("split code {c}; expected 0 (train), 1 (validation) or 2 (test)"),
            });
        }
    }
    Ok(())
}

fn check_len(array: &str, got: usize, want: usize, what: &str) -> Result<()> {
    if got == want {
        Ok(())
    } else {
        Err(DatasetError::Shape {
            array: array.into(),
            expected: format!("{want} elements ({what})"),
            got: format!("{got} elements"),
        })
    }
}

/// First non-finite value of a row-major [rows, cols] array, reported by row and column.
pub fn check_finite_rows(array: &str, v: &[f32], cols: usize) -> Result<()> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(DatasetError::NonFinite {
            array: array.into(),
            position: format!("row {}, column {}", i / cols.max(1), i % cols.max(1)),
            value: v[i].to_string(),
        }),
    }
}

/// Checks that `t` is a uniform grid starting at 0 (see the module doc); returns dt in s.
pub fn check_time_grid(t: &[f64]) -> Result<f64> {
    let nt = t.len();
    if nt < 2 {
        return Err(DatasetError::TimeGrid(format!(
            "needs at least 2 time steps, got {nt}"
        )));
    }
    if let Some(i) = t.iter().position(|x| !x.is_finite()) {
        return Err(DatasetError::NonFinite {
            array: "t".into(),
            position: format!("index {i}"),
            value: t[i].to_string(),
        });
    }
    let dt = (t[nt - 1] - t[0]) / (nt - 1) as f64;
    if dt <= 0.0 || dt.is_nan() {
        return Err(DatasetError::TimeGrid(format!(
            "not increasing: t[0] = {} s, t[{}] = {} s",
            t[0],
            nt - 1,
            t[nt - 1]
        )));
    }
    let tol = TIME_GRID_RTOL * dt;
    if t[0].abs() > tol {
        return Err(DatasetError::TimeGrid(format!(
            "starts at {} s; it must start at 0",
            t[0]
        )));
    }
    for (i, &x) in t.iter().enumerate() {
        let want = i as f64 * dt;
        if (x - want).abs() > tol {
            return Err(DatasetError::TimeGrid(format!(
                "not uniform: t[{i}] = {x} s but a uniform grid with dt = {dt} s has {want} s there \
                 (tolerance {tol:.3e} s = {TIME_GRID_RTOL} dt)"
            )));
        }
    }
    Ok(dt)
}
