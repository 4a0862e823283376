//! The aggregation behind `seakeep bench paper` and `seakeep bench accuracy`: trial rows grouped into
//! cells, mean and spread per cell, the best kind of a cell and the readings of the reports. The CLI
//! (`src/cli/paper/`) trains, times and writes; what it computes from the rows lives here.
//! Which number is meant is a [`Metric`], not a field name.

pub mod accuracy;
pub mod paper;

/// A number a trial row records, by which the benches aggregate and rank.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Test MSE in physical units squared.
    Mse,
    /// Test relative L2 error.
    RelL2,
    /// Test MSE of the trivial predictor (the training split's mean at each time step).
    TrivialMse,
    /// 1 - MSE / trivial MSE.
    Skill,
    /// Relative L2 of the fluctuation about each record's own mean.
    FluctRelL2,
    /// Wall seconds of the training.
    TrainS,
    /// CPU seconds of the training.
    CpuS,
    Epochs,
    Iterations,
    /// Records passed through the network per second of training.
    RecordsPerS,
    /// Training time at the paper's full data and budget, projected from the run's rate.
    ProjectedFullS,
}

impl Metric {
    /// The name of its column in the benches' CSV files.
    pub fn name(self) -> &'static str {
        match self {
            Metric::Mse => "mse",
            Metric::RelL2 => "rel_l2",
            Metric::TrivialMse => "trivial_mse",
            Metric::Skill => "skill",
            Metric::FluctRelL2 => "fluct_rel_l2",
            Metric::TrainS => "train_s",
            Metric::CpuS => "cpu_s",
            Metric::Epochs => "epochs",
            Metric::Iterations => "iterations",
            Metric::RecordsPerS => "records_per_s",
            Metric::ProjectedFullS => "projected_full_s",
        }
    }

    /// Whether a smaller value is the better one (errors and costs; not skill or throughput).
    pub fn lower_is_better(self) -> bool {
        !matches!(self, Metric::Skill | Metric::RecordsPerS)
    }

    /// The metric the paper ranks `response` by (`jobs::study::ranking_metric`): MSE, relative L2 for
    /// tension (whose 1,000 kN pretension dominates its MSE).
    pub fn paper(response: &str) -> Metric {
        if crate::jobs::study::ranking_metric(response) == "test_rel_l2" {
            Metric::RelL2
        } else {
            Metric::Mse
        }
    }

    /// `a` is better than `b` by this metric (NaN never is).
    pub fn better(self, a: f64, b: f64) -> bool {
        if self.lower_is_better() {
            a < b
        } else {
            a > b
        }
    }
}

/// What both benches record of one response of one trained trial; their rows add what only they keep.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct TrialResult {
    pub case: u8,
    pub response: String,
    pub trial: usize,
    pub seed: u64,
    pub params: i64,
    pub epochs: usize,
    pub iterations: usize,
    pub best_epoch: usize,
    /// Wall seconds of the training.
    pub train_s: f64,
    pub mse: f64,
    pub rel_l2: f64,
    pub trivial_rel_l2: f64,
    /// 1 - mse / trivial mse.
    pub skill: f64,
    /// Relative L2 of the fluctuation about each record's own mean (`operators::metrics`).
    pub fluct_rel_l2: f64,
    /// Wall time to predict 1,000 records (trial 0 only).
    pub predict_1000_s: Option<f64>,
    pub error: Option<String>,
}

impl TrialResult {
    /// The value of `metric`, if this part of a row records it.
    pub fn value(&self, metric: Metric) -> Option<f64> {
        Some(match metric {
            Metric::Mse => self.mse,
            Metric::RelL2 => self.rel_l2,
            Metric::Skill => self.skill,
            Metric::FluctRelL2 => self.fluct_rel_l2,
            Metric::TrainS => self.train_s,
            Metric::Epochs => self.epochs as f64,
            Metric::Iterations => self.iterations as f64,
            _ => return None,
        })
    }
}

/// A trial row: the value of a metric (NaN where the row does not record it) and whether it failed.
pub trait Measured {
    fn value(&self, metric: Metric) -> f64;
    fn failed(&self) -> bool;
}

/// Mean and sample standard deviation of the finite values (failed or diverged trials give none).
pub fn mean_std(xs: &[f64]) -> Option<(f64, f64)> {
    let finite: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    crate::jobs::study::mean_sample_std(&finite)
}

/// Mean and sample standard deviation of `metric` over the rows that did not fail.
pub fn stat<R: Measured>(rows: &[&R], metric: Metric) -> Option<(f64, f64)> {
    mean_std(
        &rows
            .iter()
            .filter(|r| !r.failed())
            .map(|r| r.value(metric))
            .collect::<Vec<_>>(),
    )
}

/// The mean of [`stat`], NaN when there is none.
pub fn mean<R: Measured>(rows: &[&R], metric: Metric) -> f64 {
    stat(rows, metric).map_or(f64::NAN, |m| m.0)
}

/// The median (the mean of the middle two for an even count; NaN for none).
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct R(f64, bool);
    impl Measured for R {
        fn value(&self, _: Metric) -> f64 {
            self.0
        }
        fn failed(&self) -> bool {
            self.1
        }
    }

    #[test]
    fn stat_skips_failed_and_non_finite_rows() {
        // 1, 2, 3 (the failed 100 and the NaN left out): mean 2, sample std 1
        let rows = [
            R(1.0, false),
            R(100.0, true),
            R(f64::NAN, false),
            R(2.0, false),
            R(3.0, false),
        ];
        let refs: Vec<&R> = rows.iter().collect();
        let (m, s) = stat(&refs, Metric::Mse).unwrap();
        assert!(
            (m - 2.0).abs() < 1e-12 && (s - 1.0).abs() < 1e-12,
            "{m} {s}"
        );
        assert!(mean(&refs[1..2], Metric::Mse).is_nan());
        assert!(stat::<R>(&[], Metric::Mse).is_none());
    }

    #[test]
    fn paper_ranks_tension_by_relative_l2_and_the_rest_by_mse() {
        assert_eq!(Metric::paper("tension"), Metric::RelL2);
        assert_eq!(Metric::paper("surge"), Metric::Mse);
        assert_eq!(Metric::paper("heave").name(), "mse");
        assert!(Metric::Mse.better(1.0, 2.0) && !Metric::Mse.better(2.0, 1.0));
        assert!(Metric::Skill.better(0.9, 0.5) && !Metric::Skill.better(f64::NAN, 0.5));
    }

    #[test]
    fn median_of_odd_even_and_no_values() {
        assert_eq!(median(vec![3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(vec![4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(vec![]).is_nan());
    }
}
