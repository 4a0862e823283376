//! The paper's error metrics (its eq. in sec. 4): per test record the mean squared error over time and the
//! relative L2 error ||y - y_hat||_2 / ||y||_2, and their means over the records. Physical units.
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SampleMetrics {
    pub mse: f64,
    pub rel_l2: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    /// Mean over records of each record's MSE.
    pub mse: f64,
    /// Mean over records of each record's relative L2 error.
    pub rel_l2: f64,
    pub per_sample: Vec<SampleMetrics>,
}

/// `pred`, `truth`: `[n, nt]`. A record whose truth is all zeros gets rel L2 against a norm of 1e-12.
pub fn evaluate(pred: &Tensor, truth: &Tensor) -> Metrics {
    let pred = pred.to_kind(Kind::Double);
    let truth = truth.to_kind(Kind::Double);
    let err = &pred - &truth;
    let mse =
        Vec::<f64>::try_from(err.square().mean_dim(1, false, Kind::Double)).unwrap_or_default();
    let num = err.square().sum_dim_intlist(1, false, Kind::Double).sqrt();
    let den = truth
        .square()
        .sum_dim_intlist(1, false, Kind::Double)
        .sqrt()
        .clamp_min(1e-12);
    let rel = Vec::<f64>::try_from(num / den).unwrap_or_default();
    let per_sample: Vec<SampleMetrics> = mse
        .iter()
        .zip(&rel)
        .map(|(&mse, &rel_l2)| SampleMetrics { mse, rel_l2 })
        .collect();
    let n = per_sample.len().max(1) as f64;
    Metrics {
        mse: per_sample.iter().map(|s| s.mse).sum::<f64>() / n,
        rel_l2: per_sample.iter().map(|s| s.rel_l2).sum::<f64>() / n,
        per_sample,
    }
}
