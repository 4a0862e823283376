//! First-order wave excitation: the heading-0 WAMIT transfer functions X(omega) of surge, heave and
//! pitch (N/m, N m/m, phase relative to eta at the origin, e^{+i omega t}), interpolated onto the
//! wave-component grid. Above the last WAMIT frequency (1.396 rad/s for MSS) X is tapered linearly to
//! zero at 2.5 rad/s, where the RAOs are already 0.01-0.05 of their peak; below the first, held.
use super::fft::Complex;
use super::platform::{interp, HydroDatabase, DOF3};

/// End of the linear taper of X above the database's highest frequency.
pub const EXCITATION_TAPER_END_RAD_S: f64 = 2.5;

/// Excitation of [surge, heave, pitch] per metre of wave amplitude at omega.
pub fn excitation_rad_s(db: &HydroDatabase, omega_rad_s: f64) -> [Complex; 3] {
    let ws: Vec<f64> = db.excitation.iter().map(|e| e.0).collect();
    let w_hi = ws[ws.len() - 1];
    let taper = if omega_rad_s <= w_hi {
        1.0
    } else if omega_rad_s >= EXCITATION_TAPER_END_RAD_S {
        0.0
    } else {
        (EXCITATION_TAPER_END_RAD_S - omega_rad_s) / (EXCITATION_TAPER_END_RAD_S - w_hi)
    };
    DOF3.map(|m| {
        let re = interp(&ws, |k| db.excitation[k].1[m].re, omega_rad_s);
        let im = interp(&ws, |k| db.excitation[k].1[m].im, omega_rad_s);
        Complex::new(re, im).scale(taper)
    })
}

/// Mean-drift coefficient T(omega, omega) of [surge, heave, pitch] (N/m^2, N m/m^2); held constant
/// outside the data (short waves keep a finite reflection drift), zero when the set has no .9.
pub fn drift_coefficient(db: &HydroDatabase, omega_rad_s: f64) -> [f64; 3] {
    if db.drift.is_empty() {
        return [0.0; 3];
    }
    let ws: Vec<f64> = db.drift.iter().map(|e| e.0).collect();
    DOF3.map(|m| interp(&ws, |k| db.drift[k].1[m], omega_rad_s))
}

/// Both transfer functions tabulated on a uniform bin grid (bins first_bin.. of spacing domega).
#[derive(Debug, Clone)]
pub struct ExcitationTable {
    pub first_bin: usize,
    pub domega_rad_s: f64,
    pub force: Vec<[Complex; 3]>,
    pub drift: Vec<[f64; 3]>,
}

impl ExcitationTable {
    pub fn new(db: &HydroDatabase, first_bin: usize, n_bins: usize, domega_rad_s: f64) -> Self {
        let w = |i: usize| (first_bin + i) as f64 * domega_rad_s;
        ExcitationTable {
            first_bin,
            domega_rad_s,
            force: (0..n_bins).map(|i| excitation_rad_s(db, w(i))).collect(),
            drift: (0..n_bins).map(|i| drift_coefficient(db, w(i))).collect(),
        }
    }
}
