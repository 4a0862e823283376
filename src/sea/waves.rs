//! Wave component synthesis: eta(t) = sum A_n cos(omega_n t + theta_n), A_n = sqrt(2 S(omega_n) domega),
//! theta_n ~ U[0, 2 pi) from a seeded ChaCha RNG, on the frequency grid omega_n = n domega of an FFT
//! of period N dt. With N dt = 1638.4 s (domega = 0.00383 rad/s) the record cannot repeat within the
//! 600 s simulated and the grid resolves slow-drift difference frequencies (domega <= 0.005 rad/s).
use super::fft::{Complex, FftPlan};
use super::spectrum::SeaState;
use rand::Rng;

/// Band of components kept: below 0.05 rad/s and above 4 rad/s the JONSWAP energy of the paper's
/// sea states (Tz 4.5-13.5 s) is below 0.1 % of m0, and the WAMIT data stop at 1.4 rad/s anyway.
pub const OMEGA_MIN_RAD_S: f64 = 0.05;
pub const OMEGA_MAX_RAD_S: f64 = 4.0;

/// A uniform time grid and its FFT: t_j = j dt, period n dt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaveGrid {
    pub dt_s: f64,
    pub n_fft: usize,
}

impl WaveGrid {
    pub fn domega_rad_s(&self) -> f64 {
        2.0 * std::f64::consts::PI / (self.n_fft as f64 * self.dt_s)
    }
    pub fn period_s(&self) -> f64 {
        self.n_fft as f64 * self.dt_s
    }
}

/// Complex amplitudes a_n = A_n e^{i theta_n} on bins `first_bin..first_bin + a.len()`.
#[derive(Debug, Clone)]
pub struct WaveComponents {
    pub domega_rad_s: f64,
    pub first_bin: usize,
    pub amplitude: Vec<Complex>,
}

impl WaveComponents {
    /// Draws one phase per bin of the kept band, in bin order, so a seed fixes the record.
    pub fn random<R: Rng>(sea: &SeaState, domega_rad_s: f64, rng: &mut R) -> WaveComponents {
        let first_bin = (OMEGA_MIN_RAD_S / domega_rad_s).ceil() as usize;
        let last_bin = (OMEGA_MAX_RAD_S / domega_rad_s).floor() as usize;
        let amplitude = (first_bin..=last_bin)
            .map(|k| {
                let w = k as f64 * domega_rad_s;
                let a = (2.0 * sea.density(w) * domega_rad_s).sqrt();
                let theta = rng.gen::<f64>() * 2.0 * std::f64::consts::PI;
                Complex::from_polar(a, theta)
            })
            .collect();
        WaveComponents {
            domega_rad_s,
            first_bin,
            amplitude,
        }
    }

    pub fn omega(&self, i: usize) -> f64 {
        (self.first_bin + i) as f64 * self.domega_rad_s
    }

    /// Sum of A_n^2 / 2, the variance of eta (m^2).
    pub fn variance_m2(&self) -> f64 {
        self.amplitude.iter().map(|a| 0.5 * a.norm_sqr()).sum()
    }
}

/// Two real signals s1 = Re sum c_k e^{i w_k t}, s2 = Re sum d_k e^{i w_k t} on the grid with one
/// complex FFT (Hermitian packing). `c`, `d` are on bins first_bin.. ; `buf` is n_fft long scratch.
/// Writes the first `out1.len()` samples.
pub fn synthesize_real_pair(
    plan: &FftPlan,
    first_bin: usize,
    c: &[Complex],
    d: &[Complex],
    buf: &mut [Complex],
    out1: &mut [f64],
    out2: &mut [f64],
) {
    let n = plan.len();
    buf.iter_mut().for_each(|z| *z = Complex::ZERO);
    for (i, (ci, di)) in c.iter().zip(d).enumerate() {
        let k = first_bin + i;
        // Z_k = c/2 + i d/2 and Z_{n-k} = conj(c)/2 + i conj(d)/2 make z = s1 + i s2.
        buf[k] = buf[k] + (ci.scale(0.5) + di.scale(0.5).times_i());
        buf[n - k] = buf[n - k] + (ci.conj().scale(0.5) + di.conj().scale(0.5).times_i());
    }
    plan.inverse_unscaled(buf);
    for (j, (o1, o2)) in out1.iter_mut().zip(out2.iter_mut()).enumerate() {
        *o1 = buf[j].re;
        *o2 = buf[j].im;
    }
}

/// The complex analytic sum q_j = sum b_k e^{i w_k t_j} on the grid (used for Newman drift).
pub fn synthesize_complex(plan: &FftPlan, first_bin: usize, b: &[Complex], buf: &mut [Complex]) {
    buf.iter_mut().for_each(|z| *z = Complex::ZERO);
    for (i, bi) in b.iter().enumerate() {
        buf[first_bin + i] = *bi;
    }
    plan.inverse_unscaled(buf);
}
