//! Slow-drift force by Newman's approximation (Newman 1974; OpenFAST WAMIT2.f90 NewmanApp):
//! F_k(t) = |sum_{T_k>0} a_m sqrt(T_k(w_m)) e^{i w_m t}|^2 - |sum_{T_k<0} a_m sqrt(-T_k(w_m)) e^{i w_m t}|^2,
//! with T_k(w, w) the mean-drift coefficient. One component gives a^2 T (the mean drift); only
//! difference frequencies appear, so it is sampled on a coarse grid and interpolated.
use super::fft::{Complex, FftPlan};
use super::waves::synthesize_complex;

/// The two spectra (positive and negative parts of T) whose analytic sums give F_k.
pub fn newman_drift_spectra(
    amplitude: &[Complex],
    drift_coeff: &[f64],
) -> (Vec<Complex>, Vec<Complex>) {
    let pos = amplitude
        .iter()
        .zip(drift_coeff)
        .map(|(a, t)| {
            if *t > 0.0 {
                a.scale(t.sqrt())
            } else {
                Complex::ZERO
            }
        })
        .collect();
    let neg = amplitude
        .iter()
        .zip(drift_coeff)
        .map(|(a, t)| {
            if *t < 0.0 {
                a.scale((-t).sqrt())
            } else {
                Complex::ZERO
            }
        })
        .collect();
    (pos, neg)
}

/// Newman drift force history on the coarse grid of `plan` (writes `out.len()` samples).
pub fn newman_drift_force(
    plan: &FftPlan,
    first_bin: usize,
    amplitude: &[Complex],
    drift_coeff: &[f64],
    buf: &mut [Complex],
    out: &mut [f64],
) {
    out.iter_mut().for_each(|v| *v = 0.0);
    let (pos, neg) = newman_drift_spectra(amplitude, drift_coeff);
    for (spec, sign) in [(pos, 1.0), (neg, -1.0)] {
        if spec.iter().all(|c| *c == Complex::ZERO) {
            continue;
        }
        synthesize_complex(plan, first_bin, &spec, buf);
        for (o, q) in out.iter_mut().zip(buf.iter()) {
            *o += sign * q.norm_sqr();
        }
    }
}
