//! Train / validation / test splits: a deterministic seeded assignment for datasets without a
//! `split` array (`operators::split` turns it into the record indices training uses).
//!
//! The assignment shuffles the row indices with ChaCha8 seeded by `seed` (rand 0.8's
//! `SliceRandom::shuffle`), then gives the first round(N·validation) shuffled rows code 1, the next
//! round(N·test) code 2 and the rest code 0. The same (N, fractions, seed) always gives the same
//! codes, on every platform.

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::error::{DatasetError, Result};
use super::{Dataset, SPLIT_TEST, SPLIT_TRAIN, SPLIT_VALIDATION};

/// Fractions of the records given to validation and test; the rest is training.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SplitFractions {
    pub validation: f64,
    pub test: f64,
}

impl Default for SplitFractions {
    /// 80 / 10 / 10.
    fn default() -> Self {
        SplitFractions {
            validation: 0.1,
            test: 0.1,
        }
    }
}

/// The seed used when the caller gives none.
pub const DEFAULT_SPLIT_SEED: u64 = 0;

/// Split codes for `n` records (see the module doc). Errors if a fraction is outside [0, 1] or
/// validation + test > 1.
pub fn assign_splits(n: usize, fractions: SplitFractions, seed: u64) -> Result<Vec<u8>> {
    let (v, t) = (fractions.validation, fractions.test);
    if !(0.0..=1.0).contains(&v) || !(0.0..=1.0).contains(&t) || v + t > 1.0 {
        return Err(DatasetError::Invalid(format!(
            "split fractions validation = {v}, test = {t}: each must be in [0, 1] and their sum ≤ 1"
        )));
    }
    let n_val = ((n as f64) * v).round() as usize;
    let n_test = (((n as f64) * t).round() as usize).min(n - n_val.min(n));
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let mut codes = vec![SPLIT_TRAIN; n];
    for (k, &i) in idx.iter().enumerate() {
        if k < n_val {
            codes[i] = SPLIT_VALIDATION;
        } else if k < n_val + n_test {
            codes[i] = SPLIT_TEST;
        }
    }
    Ok(codes)
}

/// The given rows of `ds`, in the given order, as a new dataset (a subset for fine-tuning on a
/// fraction of the records, as `examples/finetune_bench.rs` does).
pub fn select_rows(ds: &Dataset, rows: &[usize]) -> Result<Dataset> {
    super::validate(ds)?;
    let (n, nt) = (ds.len(), ds.nt());
    if let Some(&bad) = rows.iter().find(|&&i| i >= n) {
        return Err(DatasetError::Invalid(format!(
            "row {bad} selected from a dataset of {n} records"
        )));
    }
    let pick = |a: &[f32], w: usize| -> Vec<f32> {
        rows.iter()
            .flat_map(|&i| a[i * w..(i + 1) * w].iter().copied())
            .collect()
    };
    Ok(Dataset {
        t: ds.t.clone(),
        eta: pick(&ds.eta, nt),
        responses: ds
            .responses
            .iter()
            .map(|(r, a)| (*r, pick(a, nt)))
            .collect(),
        ic: pick(&ds.ic, 6),
        hs: rows.iter().map(|&i| ds.hs[i]).collect(),
        tz: rows.iter().map(|&i| ds.tz[i]).collect(),
        seed: rows.iter().map(|&i| ds.seed[i]).collect(),
        split: ds
            .split
            .as_ref()
            .map(|s| rows.iter().map(|&i| s[i]).collect()),
    })
}

/// The rows whose split code is `code`, in their original order, as a new dataset (possibly with
/// zero records). Errors if the dataset has no `split`.
pub fn select_split(ds: &Dataset, code: u8) -> Result<Dataset> {
    let split = ds.split.as_ref().ok_or_else(|| {
        DatasetError::Invalid("the dataset has no split; assign one first".into())
    })?;
    let rows: Vec<usize> = (0..split.len()).filter(|&i| split[i] == code).collect();
    select_rows(ds, &rows)
}
