//! What the server records about an uploaded or generated dataset: sizes, time step, responses
//! present, whether the initial conditions vary, the distinct sea states with their record counts,
//! split counts, and the SHA-256 of the file's bytes (to recognise re-uploads).

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::{Dataset, Response, SPLIT_TEST, SPLIT_TRAIN, SPLIT_VALIDATION};

/// One sea state (exact `hs`, `tz` pair; 0 means unknown) and how many records have it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SeaStateCount {
    pub hs: f64,
    pub tz: f64,
    pub count: usize,
}

/// Records per split code.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SplitCounts {
    pub train: usize,
    pub validation: usize,
    pub test: usize,
}

/// The summary of a dataset; serialises to the JSON the API returns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    /// Records N.
    pub n: usize,
    /// Time steps per record.
    pub nt: usize,
    /// Time step, s: (t[nt-1] − t[0]) / (nt − 1).
    pub dt: f64,
    /// Record length t[nt-1], s.
    pub duration_s: f64,
    /// Responses present, in `Response` order.
    pub responses: Vec<Response>,
    /// True if any initial condition is non-zero (varying-IC data).
    pub nonzero_ic: bool,
    /// Distinct (hs, tz), sorted by hs then tz.
    pub sea_states: Vec<SeaStateCount>,
    /// Present only if the dataset has a `split`.
    pub split_counts: Option<SplitCounts>,
    /// Lowercase hex SHA-256 of the file bytes given to [`summarize`].
    pub sha256: String,
    /// Size of those bytes.
    pub file_bytes: u64,
}

/// Lowercase hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex::encode(Sha256::digest(bytes))
}

/// Summarises a (validated) dataset read from `file_bytes`.
pub fn summarize(ds: &Dataset, file_bytes: &[u8]) -> DatasetSummary {
    let nt = ds.nt();
    let (dt, duration_s) = match (ds.t.first(), ds.t.last()) {
        (Some(a), Some(b)) if nt > 1 => ((b - a) / (nt - 1) as f64, *b),
        _ => (0.0, 0.0),
    };
    let mut pairs: Vec<(f64, f64)> = ds.hs.iter().copied().zip(ds.tz.iter().copied()).collect();
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let mut sea_states: Vec<SeaStateCount> = Vec::new();
    for (hs, tz) in pairs {
        match sea_states.last_mut() {
            Some(s) if s.hs.to_bits() == hs.to_bits() && s.tz.to_bits() == tz.to_bits() => {
                s.count += 1
            }
            _ => sea_states.push(SeaStateCount { hs, tz, count: 1 }),
        }
    }
    let split_counts = ds.split.as_ref().map(|s| {
        let count = |c: u8| s.iter().filter(|&&x| x == c).count();
        SplitCounts {
            train: count(SPLIT_TRAIN),
            validation: count(SPLIT_VALIDATION),
            test: count(SPLIT_TEST),
        }
    });
    DatasetSummary {
        n: ds.len(),
        nt,
        dt,
        duration_s,
        responses: ds.responses.keys().copied().collect(),
        nonzero_ic: ds.ic.iter().any(|&x| x != 0.0),
        sea_states,
        split_counts,
        sha256: sha256_hex(file_bytes),
        file_bytes: file_bytes.len() as u64,
    }
}
