//! The ceiling: how much of a response any model of the wave record could predict.
//!
//! A zero-IC record starts from rest in calm water and every load is computed from its own sea, so
//! its response is a function of its eta, with one exception: the wave excitation is non-causal (the
//! wave reaches the hull's front before the reference point where eta is recorded), so the last seconds
//! of a record also respond to waves that come after it. A varying-IC record adds the history before
//! its window, of which `ic` carries only positions and velocities. No model of the record can know
//! those waves.
//!
//! The part of the response they drive is measured directly: each record is simulated a second time
//! with another future, a second draw of the sea after the record's last sample from its distribution
//! *given the record* (a Gaussian process conditioned on the record's last 100 s: the sea's
//! autocovariance follows from its spectrum, and `other + K (eta - other)` on the past, K the kriging
//! weights, is such a draw when `other` is an independent realisation; Rasmussen & Williams, Gaussian
//! Processes for Machine Learning, 2006, sec. 2.2). Two draws y_a, y_b of the response given the
//! record differ by twice its conditional variance on average, E|y_a - y_b|^2 = 2 E Var(y | record),
//! which is the error of the best possible predictor, E[y | record]. So
//! - `skill_ceiling` = 1 - E Var(y | record) / MSE_trivial: the skill no model of the record can pass;
//! - `min_rel_l2`: the relative L2 error of that best predictor, per record, averaged.
//!
//! The second record's sea is projected back onto the simulator's band (0.05-4 rad/s) like every built-up
//! sea; the splice's out-of-band part moves eta within the record by 2-8e-4 of its norm (case 2's
//! Tz 8.5 s; up to 4e-3 at Tz 13.5 s, whose longer waves leak more below 0.05 rad/s) and the motions
//! by a few 1e-3 throughout, a floor that adds about a tenth to the conditional variance measured on
//! case 2's sea (the last 10 s, where the future is felt, change ten times more). The figures are
//! therefore slightly pessimistic: the true ceiling is, if anything, a little higher.
//!
//! The history before a varying-IC window is not redrawn (a second draw would have to keep `ic`, which
//! a simulation cannot condition on), so for those cases the figures bound from above what is
//! predictable: they include only the future's share.

use rayon::prelude::*;

use super::generate::record_seed;
use super::record::{InitialConditions, Record, Simulator};
use super::spectrum::SpectrumOptions;
use super::SeaError;
use crate::dataset::Response;

/// Seconds of the record, up to its last sample, that the other future is conditioned on. The sea's
/// autocovariance at 100 s is a few per cent of its variance for the paper's spectra (Tp up to 17 s,
/// gamma 3.3), and the excitation reaches a few seconds ahead, so a longer past changes nothing the
/// record's response sees.
pub const CONDITIONING_S: f64 = 100.0;

/// Relative nugget on the conditioning covariance: eta sampled at 0.2 s is band-limited to 4 rad/s,
/// so the 500 x 500 covariance has far fewer than 500 significant eigenvalues; 1e-8 of the variance keeps
/// its Cholesky factor finite without changing the kriging weights where the sea has energy.
const NUGGET: f64 = 1e-8;

/// Replaces `eta` after sample `end` by a draw conditioned on `eta[end + 1 - p ..= end]`:
/// `eta[j] = other[j] + sum_i cov[j - p_i] alpha_i` for j > end, with `Sigma_PP alpha = (eta - other)_P`.
/// `other` is an independent realisation of the same sea on the same periodic grid; `cov[k]` its
/// autocovariance at lag k samples (k = 0..n). Samples up to `end` are left as they are.
pub(crate) fn splice_conditioned(
    eta: &mut [f64],
    other: &[f64],
    end: usize,
    cov: &[f64],
    dt_s: f64,
) {
    let n = eta.len();
    let p = ((CONDITIONING_S / dt_s).round() as usize).clamp(1, end + 1);
    let first = end + 1 - p;
    let mut sigma = vec![0.0; p * p];
    for i in 0..p {
        for j in 0..p {
            sigma[i * p + j] = cov[i.abs_diff(j)];
        }
    }
    let residual: Vec<f64> = (first..=end).map(|k| eta[k] - other[k]).collect();
    let mut nugget = NUGGET * cov[0].max(f64::MIN_POSITIVE);
    // a nugget 100x larger per failed try (a variance of zero, a calm sea, needs none: alpha stays 0)
    let alpha = loop {
        let mut x = residual.clone();
        if cholesky_solve(&sigma, &mut x, p, nugget) {
            break x;
        }
        nugget *= 100.0;
    };
    for j in end + 1..n {
        let correction: f64 = alpha
            .iter()
            .enumerate()
            .map(|(i, a)| cov[j - (first + i)] * a)
            .sum();
        eta[j] = other[j] + correction;
    }
}

/// Solves (A + nugget I) x = b in place (A symmetric, `k x k`, row-major) by Cholesky; false when the
/// factorisation meets a non-positive pivot.
fn cholesky_solve(a: &[f64], b: &mut [f64], k: usize, nugget: f64) -> bool {
    let mut l = a.to_vec();
    for i in 0..k {
        l[i * k + i] += nugget;
    }
    for j in 0..k {
        let mut d = l[j * k + j];
        for m in 0..j {
            d -= l[j * k + m] * l[j * k + m];
        }
        if d.is_nan() || d <= 0.0 {
            return false;
        }
        let d = d.sqrt();
        l[j * k + j] = d;
        for i in j + 1..k {
            let mut s = l[i * k + j];
            for m in 0..j {
                s -= l[i * k + m] * l[j * k + m];
            }
            l[i * k + j] = s / d;
        }
    }
    for i in 0..k {
        let mut s = b[i];
        for m in 0..i {
            s -= l[i * k + m] * b[m];
        }
        b[i] = s / l[i * k + i];
    }
    for i in (0..k).rev() {
        let mut s = b[i];
        for m in i + 1..k {
            s -= l[m * k + i] * b[m];
        }
        b[i] = s / l[i * k + i];
    }
    true
}

/// What no model of the record can predict of one response, measured on `records` pairs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ResponseCeiling {
    pub response: Response,
    /// 1 - E Var(y | record) / MSE_trivial, MSE_trivial about these records' mean at each time step:
    /// the highest skill a model of the record can reach.
    pub skill_ceiling: f64,
    /// The best predictor's relative L2 error, sqrt(|y_a - y_b|^2 / 2) / |y_a| per record, averaged.
    pub min_rel_l2: f64,
    /// The same of each record's fluctuation about its own time mean (the tension metric).
    pub min_fluct_rel_l2: f64,
}

/// The ceiling of a sea state's records (see the module docs).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Ceiling {
    pub hs_m: f64,
    pub tz_s: f64,
    pub initial: InitialConditions,
    pub records: usize,
    /// The largest relative change of a record's eta between its two futures (band-limiting of the
    /// splice; the pair is only meaningful while this is small, below 1e-3).
    pub eta_change: f64,
    pub responses: Vec<ResponseCeiling>,
}

/// Simulates `records` records of (hs, tz) twice each (seeds `record_seed(seed, i)`, the other futures
/// from a second seed stream) and measures the ceiling of every response. Uses the current rayon pool.
pub fn ceiling(
    sim: &Simulator,
    hs_m: f64,
    tz_s: f64,
    records: usize,
    seed: u64,
    initial: InitialConditions,
    spectrum: &SpectrumOptions,
) -> Result<Ceiling, SeaError> {
    if records < 2 {
        return Err(SeaError::invalid(
            "records",
            "a ceiling needs at least 2 records",
        ));
    }
    let pairs: Vec<(Record, Record)> = (0..records)
        .into_par_iter()
        .map(|i| {
            let s = record_seed(seed, i);
            let other = record_seed(!seed, i);
            Ok((
                sim.record(hs_m, tz_s, s, initial, spectrum)?,
                sim.record_with_other_future(hs_m, tz_s, s, other, initial, spectrum)?,
            ))
        })
        .collect::<Result<_, SeaError>>()?;
    let eta_change = pairs
        .iter()
        .map(|(a, b)| rel(&diff(&a.eta_m, &b.eta_m), &a.eta_m))
        .fold(0.0, f64::max);
    let responses = Response::ALL
        .iter()
        .map(|&response| {
            let get = |r: &Record| -> Vec<f64> {
                match response {
                    Response::Surge => r.surge_m.clone(),
                    Response::Heave => r.heave_m.clone(),
                    Response::Pitch => r.pitch_deg.clone(),
                    Response::Tension => r.tension_kn.clone(),
                }
            };
            let ys: Vec<(Vec<f64>, Vec<f64>)> =
                pairs.iter().map(|(a, b)| (get(a), get(b))).collect();
            response_ceiling(response, &ys)
        })
        .collect();
    Ok(Ceiling {
        hs_m,
        tz_s,
        initial,
        records,
        eta_change,
        responses,
    })
}

fn response_ceiling(response: Response, ys: &[(Vec<f64>, Vec<f64>)]) -> ResponseCeiling {
    let nt = ys[0].0.len();
    let n = ys.len() as f64;
    let mean_t: Vec<f64> = (0..nt)
        .map(|t| ys.iter().map(|(a, _)| a[t]).sum::<f64>() / n)
        .collect();
    let trivial_mse = ys
        .iter()
        .map(|(a, _)| diff(a, &mean_t).iter().map(|d| d * d).sum::<f64>())
        .sum::<f64>()
        / (n * nt as f64);
    let conditional_mse = ys
        .iter()
        .map(|(a, b)| 0.5 * diff(a, b).iter().map(|d| d * d).sum::<f64>())
        .sum::<f64>()
        / (n * nt as f64);
    let half = |d: Vec<f64>| d.iter().map(|x| x * x / 2.0).sum::<f64>().sqrt();
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-12);
    let min_rel_l2 = ys
        .iter()
        .map(|(a, b)| half(diff(a, b)) / norm(a))
        .sum::<f64>()
        / n;
    let min_fluct_rel_l2 = ys
        .iter()
        .map(|(a, b)| {
            let (fa, fb) = (fluctuation(a), fluctuation(b));
            half(diff(&fa, &fb)) / norm(&fa)
        })
        .sum::<f64>()
        / n;
    ResponseCeiling {
        response,
        skill_ceiling: if trivial_mse > 0.0 {
            1.0 - conditional_mse / trivial_mse
        } else {
            f64::NAN
        },
        min_rel_l2,
        min_fluct_rel_l2,
    }
}

fn diff(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x - y).collect()
}

fn fluctuation(a: &[f64]) -> Vec<f64> {
    let m = a.iter().sum::<f64>() / a.len().max(1) as f64;
    a.iter().map(|x| x - m).collect()
}

fn rel(d: &[f64], a: &[f64]) -> f64 {
    let n = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    n(d) / n(a).max(1e-12)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cholesky_solves_a_small_system() {
        // [[4, 2], [2, 3]] x = [2, 1] -> x = [0.5, 0]
        let a = [4.0, 2.0, 2.0, 3.0];
        let mut b = [2.0, 1.0];
        assert!(cholesky_solve(&a, &mut b, 2, 0.0));
        assert!((b[0] - 0.5).abs() < 1e-12 && b[1].abs() < 1e-12, "{b:?}");
        assert!(!cholesky_solve(
            &[1.0, 2.0, 2.0, 1.0],
            &mut [1.0, 1.0],
            2,
            0.0
        ));
    }

    #[test]
    fn the_splice_keeps_the_past_and_continues_it() {
        // a single cosine: its conditioned future given a full period of past is the cosine itself
        let n = 4096;
        let dt = 0.2;
        let w = 2.0 * std::f64::consts::PI * 40.0 / (n as f64 * dt);
        let cov: Vec<f64> = (0..n).map(|k| 0.5 * (w * k as f64 * dt).cos()).collect();
        let mut eta: Vec<f64> = (0..n).map(|k| (w * k as f64 * dt + 0.3).cos()).collect();
        let truth = eta.clone();
        let other: Vec<f64> = (0..n).map(|k| (w * k as f64 * dt + 2.0).cos()).collect();
        splice_conditioned(&mut eta, &other, 999, &cov, dt);
        assert_eq!(eta[..1000], truth[..1000]);
        let err = (1000..1500)
            .map(|k| (eta[k] - truth[k]).abs())
            .fold(0.0, f64::max);
        assert!(
            err < 1e-4,
            "a deterministic sea continues itself: error {err}"
        );
    }

    #[test]
    fn the_spliced_future_is_a_draw_given_the_past() {
        // a random sea of 60 components on the band 0.4-1.2 rad/s; 60 independent "other" seas
        use rand::{Rng, SeedableRng};
        let n = 4096;
        let dt = 0.2;
        let dw = 2.0 * std::f64::consts::PI / (n as f64 * dt);
        let bins: Vec<usize> = (0..60).map(|i| 52 + 2 * i).collect();
        let amp = |k: usize| (-(((k as f64 * dw) - 0.8) / 0.25).powi(2)).exp();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let sea = |rng: &mut rand_chacha::ChaCha8Rng| -> Vec<f64> {
            let phases: Vec<f64> = bins
                .iter()
                .map(|_| rng.gen::<f64>() * std::f64::consts::TAU)
                .collect();
            (0..n)
                .map(|j| {
                    bins.iter()
                        .zip(&phases)
                        .map(|(&k, p)| amp(k) * (k as f64 * dw * j as f64 * dt + p).cos())
                        .sum()
                })
                .collect()
        };
        let cov: Vec<f64> = (0..n)
            .map(|lag| {
                bins.iter()
                    .map(|&k| 0.5 * amp(k).powi(2) * (k as f64 * dw * lag as f64 * dt).cos())
                    .sum()
            })
            .collect();
        let truth = sea(&mut rng);
        let end = 999;
        let (mut next, mut far) = (Vec::new(), Vec::new());
        for _ in 0..60 {
            let mut eta = truth.clone();
            splice_conditioned(&mut eta, &sea(&mut rng), end, &cov, dt);
            assert_eq!(eta[..=end], truth[..=end]);
            next.push(eta[end + 1] - truth[end + 1]);
            far.push(eta[end + 1500]);
        }
        let ms = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64;
        // one sample (0.2 s) ahead the past fixes the sea: a tiny conditional variance ...
        assert!(ms(&next) < 1e-4 * cov[0], "{} vs {}", ms(&next), cov[0]);
        // ... 300 s ahead it is forgotten: the draws spread with the sea's own variance
        let v = ms(&far);
        assert!(
            (0.6 * cov[0]..1.5 * cov[0]).contains(&v),
            "{v} vs {}",
            cov[0]
        );
    }
}
