//! JONSWAP wave spectrum per DNV-RP-C205 (sec. 3.5.5): sigma 0.07 / 0.09, normaliser 1 - 0.287 ln gamma,
//! parameterised by Hs and Tz with Tp from DNV's Tz/Tp ratio. gamma = 1 is Pierson-Moskowitz.
//! S(omega) is one-sided in m^2 s/rad, so m0 = int S domega = Hs^2 / 16.
use super::SeaError;

/// Gravity of the shipped WAMIT database (ULEN = 1, g = 9.81), used for every g in the module.
pub const G_M_S2: f64 = 9.81;

/// How the peak-enhancement factor gamma is chosen.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SpectrumOptions {
    /// Peak enhancement when `dnv_gamma` is false. 3.3 is the North Sea JONSWAP mean (DNV default).
    pub gamma: f64,
    /// Use DNV-RP-C205's gamma(Tp / sqrt(Hs)) rule instead of the fixed `gamma`.
    pub dnv_gamma: bool,
}

impl Default for SpectrumOptions {
    fn default() -> Self {
        SpectrumOptions {
            gamma: 3.3,
            dnv_gamma: false,
        }
    }
}

/// DNV-RP-C205 eq. 3.5.5: Tz / Tp as a function of gamma (valid 1 <= gamma < 7).
pub fn tz_over_tp(gamma: f64) -> f64 {
    0.6673 + 0.05037 * gamma - 0.006230 * gamma * gamma + 0.0003341 * gamma.powi(3)
}

/// DNV-RP-C205 recommended gamma from t = Tp / sqrt(Hs) (Tp in s, Hs in m).
pub fn dnv_gamma(hs_m: f64, tp_s: f64) -> f64 {
    let t = tp_s / hs_m.sqrt();
    if t <= 3.6 {
        5.0
    } else if t < 5.0 {
        (5.75 - 1.15 * t).exp()
    } else {
        1.0
    }
}

/// One-sided JONSWAP density S(omega) in m^2 s/rad.
pub fn jonswap_density(omega_rad_s: f64, hs_m: f64, tp_s: f64, gamma: f64) -> f64 {
    if omega_rad_s <= 0.0 {
        return 0.0;
    }
    let wp = 2.0 * std::f64::consts::PI / tp_s;
    let sigma = if omega_rad_s <= wp { 0.07 } else { 0.09 };
    let a_gamma = 1.0 - 0.287 * gamma.ln();
    let r = wp / omega_rad_s;
    let pm =
        5.0 / 16.0 * hs_m * hs_m * wp.powi(4) * omega_rad_s.powi(-5) * (-1.25 * r.powi(4)).exp();
    let peak = (-(omega_rad_s - wp).powi(2) / (2.0 * sigma * sigma * wp * wp)).exp();
    a_gamma * pm * gamma.powf(peak)
}

/// A sea state as the simulator uses it: Hs and Tz as given, gamma and Tp derived.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeaState {
    pub hs_m: f64,
    pub tz_s: f64,
    pub tp_s: f64,
    pub gamma: f64,
}

impl SeaState {
    /// Tz held fixed, Tp = Tz / (Tz/Tp)(gamma) ("partially specified" JONSWAP in OrcaFlex's words).
    pub fn from_hs_tz(hs_m: f64, tz_s: f64, opts: &SpectrumOptions) -> Result<SeaState, SeaError> {
        if !(hs_m.is_finite() && hs_m > 0.0 && hs_m < 30.0) {
            return Err(SeaError::invalid(
                "hs",
                format!("expected 0 < Hs < 30 m, got {hs_m}"),
            ));
        }
        if !(tz_s.is_finite() && (2.0..=30.0).contains(&tz_s)) {
            return Err(SeaError::invalid(
                "tz",
                format!("expected 2 <= Tz <= 30 s, got {tz_s}"),
            ));
        }
        let gamma = if opts.dnv_gamma {
            // gamma and Tp depend on each other; f(g) = dnv(Hs, Tz/ratio(g)) - g has a sign change on [1, 5].
            let f = |g: f64| dnv_gamma(hs_m, tz_s / tz_over_tp(g)) - g;
            let (mut lo, mut hi) = (1.0, 5.0);
            if f(lo) <= 0.0 {
                1.0
            } else if f(hi) >= 0.0 {
                5.0
            } else {
                for _ in 0..60 {
                    let mid = 0.5 * (lo + hi);
                    if f(mid) > 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                0.5 * (lo + hi)
            }
        } else {
            opts.gamma
        };
        if !(gamma.is_finite() && (1.0..=7.0).contains(&gamma)) {
            return Err(SeaError::invalid(
                "spectrum.gamma",
                format!("expected 1 <= gamma <= 7 (DNV range of validity), got {gamma}"),
            ));
        }
        Ok(SeaState {
            hs_m,
            tz_s,
            tp_s: tz_s / tz_over_tp(gamma),
            gamma,
        })
    }

    pub fn density(&self, omega_rad_s: f64) -> f64 {
        jonswap_density(omega_rad_s, self.hs_m, self.tp_s, self.gamma)
    }
}
