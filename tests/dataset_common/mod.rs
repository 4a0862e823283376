//! Shared helpers of the integration tests.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::PathBuf;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seakeep::dataset::{Dataset, Response};

/// A random valid dataset: `n` records of `nt` steps at dt = 0.2 s, the given responses,
/// non-zero ICs, a split if `with_split`.
pub fn sample(n: usize, nt: usize, responses: &[Response], with_split: bool, seed: u64) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut rec =
        |scale: f32| -> Vec<f32> { (0..n * nt).map(|_| rng.gen_range(-scale..scale)).collect() };
    let eta = rec(3.0);
    let responses: BTreeMap<Response, Vec<f32>> =
        responses.iter().map(|&r| (r, rec(2.0))).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 1);
    let ic = (0..n * 6).map(|_| rng.gen_range(-1.0f32..1.0)).collect();
    Dataset {
        t: (0..nt).map(|i| i as f64 * 0.2).collect(),
        eta,
        responses,
        ic,
        hs: (0..n).map(|i| [5.5, 3.25][i % 2]).collect(),
        tz: (0..n).map(|i| [13.5, 9.125][i % 2]).collect(),
        seed: (0..n).map(|i| 1000 + i as i64).collect(),
        split: with_split.then(|| (0..n).map(|_| rng.gen_range(0..3u8)).collect()),
    }
}

/// The same dataset with its rows ordered train, validation, test (the paper layout's order).
pub fn sorted_by_split(ds: &Dataset) -> Dataset {
    let s = ds.split.as_ref().expect("split");
    let mut rows: Vec<usize> = (0..ds.len()).collect();
    rows.sort_by_key(|&i| s[i]);
    seakeep::dataset::select_rows(ds, &rows).expect("a valid dataset")
}

/// A fresh empty directory under the system temp dir, unique to this test.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("seakeep-data-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

pub fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/dataset")
        .join(name)
}
