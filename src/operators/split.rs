//! Which records train, validate and test (the dataset's `split`, or a seeded 80/10/10 one), the checks a
//! dataset must pass before training, and the dataset fingerprint stored in checkpoints.
use sha2::{Digest, Sha256};

use super::spec::ModelSpec;
use super::{OperatorError, Result};
use crate::dataset::{
    assign_splits, Dataset, Response, SplitFractions, SPLIT_TEST, SPLIT_TRAIN, SPLIT_VALIDATION,
};

/// SHA-256 over the dataset's shape and arrays (t, eta, all responses, ic, split), hex-encoded.
pub fn dataset_fingerprint(ds: &Dataset) -> String {
    let mut h = Sha256::new();
    h.update((ds.len() as u64).to_le_bytes());
    h.update((ds.nt() as u64).to_le_bytes());
    ds.t.iter().for_each(|v| h.update(v.to_le_bytes()));
    ds.eta.iter().for_each(|v| h.update(v.to_le_bytes()));
    for (r, values) in &ds.responses {
        h.update(r.name().as_bytes());
        values.iter().for_each(|v| h.update(v.to_le_bytes()));
    }
    ds.ic.iter().for_each(|v| h.update(v.to_le_bytes()));
    if let Some(s) = &ds.split {
        h.update(s);
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// Record indices of the train, validation and test splits: the dataset's own `split`, or else a seeded
/// one with `fractions` = (train, validation) drawn by `dataset::assign_splits`.
pub fn split_indices(ds: &Dataset, fractions: (f64, f64), seed: u64) -> Result<[Vec<i64>; 3]> {
    let n = ds.len();
    let drawn;
    let codes: &[u8] = match &ds.split {
        Some(s) => {
            if s.len() != n {
                return Err(OperatorError::Dataset(format!(
                    "split has {} entries for {n} records",
                    s.len()
                )));
            }
            s
        }
        None => {
            let (ft, fv) = fractions;
            if !(ft > 0.0 && fv >= 0.0 && ft + fv < 1.0) {
                return Err(OperatorError::InvalidOptions(format!(
                    "split_fractions {fractions:?}: need train > 0, validation >= 0 and their sum < 1"
                )));
            }
            let f = SplitFractions {
                validation: fv,
                test: 1.0 - ft - fv,
            };
            drawn = assign_splits(n, f, seed ^ 0x5eed_0005_0117)
                .map_err(|e| OperatorError::InvalidOptions(e.to_string()))?;
            &drawn
        }
    };
    let mut out: [Vec<i64>; 3] = Default::default();
    for (i, &c) in codes.iter().enumerate() {
        match c {
            SPLIT_TRAIN => out[0].push(i as i64),
            SPLIT_VALIDATION => out[1].push(i as i64),
            SPLIT_TEST => out[2].push(i as i64),
            other => {
                return Err(OperatorError::Dataset(format!(
                    "split[{i}] = {other}; expected 0 (train), 1 (validation) or 2 (test)"
                )))
            }
        }
    }
    if out[0].is_empty() || out[2].is_empty() {
        return Err(OperatorError::Dataset(format!(
            "need at least one training and one test record, got {} and {} of {n}",
            out[0].len(),
            out[2].len()
        )));
    }
    Ok(out)
}

/// Refuses a dataset that does not fit the spec, saying which array is wrong.
pub fn check_dataset(ds: &Dataset, response: Response, spec: &ModelSpec) -> Result<()> {
    let (n, nt) = (ds.len(), ds.nt());
    if nt != spec.io().nt {
        return Err(OperatorError::Dataset(format!(
            "records have {nt} points but the {} spec expects nt = {}; set nt in the spec to {nt}",
            spec.kind(),
            spec.io().nt
        )));
    }
    let y = ds.responses.get(&response).ok_or_else(|| {
        let have: Vec<&str> = ds.responses.keys().map(|r| r.name()).collect();
        OperatorError::Dataset(format!(
            "no {} response in the dataset (it has {have:?})",
            response.name()
        ))
    })?;
    for (what, len, want) in [
        ("eta", ds.eta.len(), n * nt),
        (response.name(), y.len(), n * nt),
        ("ic", ds.ic.len(), n * 6),
    ] {
        if len != want {
            return Err(OperatorError::Dataset(format!(
                "{what} has {len} values, expected {want} ({n} records)"
            )));
        }
    }
    for (what, values) in [("eta", &ds.eta), (response.name(), y), ("ic", &ds.ic)] {
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(OperatorError::Dataset(format!(
                "{what} holds a non-finite value at record {}, index {}",
                i / if what == "ic" { 6 } else { nt },
                i % if what == "ic" { 6 } else { nt }
            )));
        }
    }
    Ok(())
}
