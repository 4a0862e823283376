//! The hydrodynamic database of a platform in SI units: A(omega), B(omega), A(0), A(inf), C, M,
//! heading-0 excitation and mean drift, dimensionalised from a WAMIT set (L = ULEN):
//! A = Abar rho L^k, B = Bbar rho L^k omega (k = 3, 4, 5 for translation-translation, mixed,
//! rotation-rotation); X = Xbar rho g L^m (m = 2 forces, 3 moments); C = Cbar rho g L^k (k = 2 + number
//! of rotational indices); mean drift = Fbar rho g L^m (m = 1 forces, 2 moments), per unit amplitude^2.
//! Coefficients are about the WAMIT origin (on the SWL); the .hst must already hold the gravity term
//! (true for MSS, whose CG is at z = -0.5 m; OC4 and IEA-15 .hst files are buoyancy only).
use super::fft::Complex;
use super::wamit::{parse_drift, parse_frc, parse_hydrostatics, parse_radiation, parse_response};
use super::SeaError;
use std::path::Path;

/// Zero-based WAMIT mode indices of the simulated degrees of freedom: surge, heave, pitch.
pub const DOF3: [usize; 3] = [0, 2, 4];

pub type Mat6 = [[f64; 6]; 6];

/// Physical constants used to dimensionalise a WAMIT set.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WamitUnits {
    pub rho_kg_m3: f64,
    pub g_m_s2: f64,
    pub ulen_m: f64,
}

impl Default for WamitUnits {
    /// The values the MSS set was run with (semisub.out): rho 1025, g 9.81, ULEN 1.
    fn default() -> Self {
        WamitUnits {
            rho_kg_m3: 1025.0,
            g_m_s2: 9.81,
            ulen_m: 1.0,
        }
    }
}

/// File contents of a WAMIT set (.9 and .4 optional: no drift, no RAO check without them).
#[derive(Debug, Clone, Copy)]
pub struct WamitTexts<'a> {
    pub stem: &'a str,
    pub radiation_1: &'a str,
    pub excitation_3: &'a str,
    pub hydrostatics_hst: &'a str,
    pub forces_frc: &'a str,
    pub drift_9: Option<&'a str>,
    pub rao_4: Option<&'a str>,
}

#[derive(Debug, Clone)]
pub struct HydroDatabase {
    pub name: String,
    pub units: WamitUnits,
    /// Ascending wave frequencies of the finite-period rows of the .1 file, rad/s.
    pub omega_rad_s: Vec<f64>,
    /// Added mass at each `omega_rad_s` (kg, kg m, kg m^2).
    pub added_mass: Vec<Mat6>,
    /// Radiation damping at each `omega_rad_s` (N s/m, N s, N m s/rad).
    pub damping: Vec<Mat6>,
    pub added_mass_zero: Option<Mat6>,
    pub added_mass_infinite: Mat6,
    /// Hydrostatic and gravity restoring about the origin (N/m, N/rad, N m/rad).
    pub hydrostatic: Mat6,
    /// Rigid-body mass matrix about the origin (.frc, IALTFRC = 2).
    pub mass: Mat6,
    pub external_damping: Mat6,
    pub external_stiffness: Mat6,
    /// Heading-0 excitation per metre of wave amplitude, ascending omega: (omega, X) in N/m, N m/m.
    pub excitation: Vec<(f64, [Complex; 6])>,
    /// Heading-0 mean drift per m^2 of amplitude, ascending omega (N/m^2, N m/m^2); empty without .9.
    pub drift: Vec<(f64, [f64; 6])>,
    /// Heading-0 motion RAOs of the .4 file (m/m, rad/m), ascending omega; empty without .4.
    pub rao: Vec<(f64, [Complex; 6])>,
}

fn omega_of(period_s: f64) -> f64 {
    2.0 * std::f64::consts::PI / period_s
}

fn rot(i: usize) -> i32 {
    i32::from(i >= 3)
}

/// Groups rows by period into ascending-omega lists of per-mode values.
fn by_omega<T: Copy>(rows: impl Iterator<Item = (f64, usize, T)>, zero: T) -> Vec<(f64, [T; 6])> {
    let mut out: Vec<(f64, [T; 6])> = Vec::new();
    for (per, i, v) in rows {
        let w = omega_of(per);
        match out
            .iter_mut()
            .find(|(w0, _)| (w0 - w).abs() < 1e-9 * w.max(1.0))
        {
            Some((_, vals)) => vals[i] = v,
            None => {
                let mut vals = [zero; 6];
                vals[i] = v;
                out.push((w, vals));
            }
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0));
    out
}

fn is_heading_zero(beta_deg: f64) -> bool {
    beta_deg.abs() < 1e-6
}

impl HydroDatabase {
    /// The shipped MSS semi-submersible (cybergalactic/MSS, MIT licence), embedded in the binary.
    pub fn mss_semisub() -> Result<HydroDatabase, SeaError> {
        macro_rules! mss {
            ($ext:literal) => {
                include_str!(concat!(
                    env!("CARGO_MANIFEST_DIR"),
                    "/data/platforms/mss-semisub/semisub.",
                    $ext
                ))
            };
        }
        let texts = WamitTexts {
            stem: "mss-semisub/semisub",
            radiation_1: mss!("1"),
            excitation_3: mss!("3"),
            hydrostatics_hst: mss!("hst"),
            forces_frc: mss!("frc"),
            drift_9: Some(mss!("9")),
            rao_4: Some(mss!("4")),
        };
        HydroDatabase::from_texts(&texts, WamitUnits::default())
    }

    /// Loads `dir/stem.{1,3,hst,frc}` and, when present, `dir/stem.{9,4}`.
    pub fn load_dir(dir: &Path, stem: &str, units: WamitUnits) -> Result<HydroDatabase, SeaError> {
        let read = |ext: &str| -> Result<String, SeaError> {
            let path = dir.join(format!("{stem}.{ext}"));
            std::fs::read_to_string(&path).map_err(|source| SeaError::Io { path, source })
        };
        let optional = |ext: &str| -> Result<Option<String>, SeaError> {
            let path = dir.join(format!("{stem}.{ext}"));
            match std::fs::read_to_string(&path) {
                Ok(s) => Ok(Some(s)),
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
                Err(source) => Err(SeaError::Io { path, source }),
            }
        };
        let (one, three, hst, frc) = (read("1")?, read("3")?, read("hst")?, read("frc")?);
        let (nine, four) = (optional("9")?, optional("4")?);
        let full_stem = dir.join(stem).display().to_string();
        let texts = WamitTexts {
            stem: &full_stem,
            radiation_1: &one,
            excitation_3: &three,
            hydrostatics_hst: &hst,
            forces_frc: &frc,
            drift_9: nine.as_deref(),
            rao_4: four.as_deref(),
        };
        HydroDatabase::from_texts(&texts, units)
    }

    pub fn from_texts(t: &WamitTexts<'_>, units: WamitUnits) -> Result<HydroDatabase, SeaError> {
        let (rho, g, l) = (units.rho_kg_m3, units.g_m_s2, units.ulen_m);
        let f1 = format!("{}.1", t.stem);
        let k_rad = |i: usize, j: usize| rho * l.powi(3 + rot(i) + rot(j));
        let rows = parse_radiation(&f1, t.radiation_1)?;
        let mut a_zero: Option<Mat6> = None;
        let mut a_inf: Option<Mat6> = None;
        let mut finite: Vec<(f64, Mat6, Mat6)> = Vec::new();
        for r in &rows {
            let (i, j) = (r.i - 1, r.j - 1);
            let a = r.a_bar * k_rad(i, j);
            if r.period_s < -0.5 {
                a_zero.get_or_insert([[0.0; 6]; 6])[i][j] = a;
            } else if r.period_s.abs() < 1e-12 {
                a_inf.get_or_insert([[0.0; 6]; 6])[i][j] = a;
            } else if r.period_s > 0.0 {
                let w = omega_of(r.period_s);
                let b = r.b_bar * k_rad(i, j) * w;
                let entry = match finite.iter().position(|(w0, _, _)| (w0 - w).abs() < 1e-9) {
                    Some(p) => &mut finite[p],
                    None => {
                        finite.push((w, [[0.0; 6]; 6], [[0.0; 6]; 6]));
                        let last = finite.len() - 1;
                        &mut finite[last]
                    }
                };
                entry.1[i][j] = a;
                entry.2[i][j] = b;
            } else {
                return Err(SeaError::MissingData {
                    file: f1.clone(),
                    message: format!("unexpected period {} (only -1, 0 or positive)", r.period_s),
                });
            }
        }
        let added_mass_infinite = a_inf.ok_or_else(|| SeaError::MissingData {
            file: f1.clone(),
            message: "no PER = 0 rows (infinite-frequency added mass), which the Cummins equation needs; \
                      rerun WAMIT with period 0 in the period list"
                .into(),
        })?;
        finite.sort_by(|a, b| a.0.total_cmp(&b.0));
        if finite.len() < 4 {
            return Err(SeaError::MissingData {
                file: f1,
                message: format!(
                    "only {} finite periods; need at least 4 for a retardation kernel",
                    finite.len()
                ),
            });
        }

        let f3 = format!("{}.3", t.stem);
        let x_scale = |i: usize| rho * g * l.powi(2 + rot(i));
        let exc_rows = parse_response(&f3, t.excitation_3)?;
        let excitation = by_omega(
            exc_rows
                .iter()
                .filter(|r| is_heading_zero(r.beta_deg) && r.period_s > 0.0)
                .map(|r| {
                    (
                        r.period_s,
                        r.i - 1,
                        Complex::new(r.re, r.im).scale(x_scale(r.i - 1)),
                    )
                }),
            Complex::ZERO,
        );
        if excitation.len() < 2 {
            return Err(SeaError::MissingData {
                file: f3,
                message: "no heading BETA = 0 excitation rows (waves toward +x are required)"
                    .into(),
            });
        }

        let fh = format!("{}.hst", t.stem);
        let c_bar = parse_hydrostatics(&fh, t.hydrostatics_hst)?;
        let mut hydrostatic = [[0.0; 6]; 6];
        for i in 0..6 {
            for j in 0..6 {
                hydrostatic[i][j] = c_bar[i][j] * rho * g * l.powi(2 + rot(i) + rot(j));
            }
        }
        if hydrostatic[2][2] <= 0.0 {
            return Err(SeaError::MissingData {
                file: fh,
                message: "C(3,3) must be positive (heave restoring of a floating body)".into(),
            });
        }

        let frc = parse_frc(&format!("{}.frc", t.stem), t.forces_frc)?;

        let drift = match t.drift_9 {
            Some(text) => {
                let f9 = format!("{}.9", t.stem);
                let d_scale = |i: usize| rho * g * l.powi(1 + rot(i));
                by_omega(
                    parse_drift(&f9, text)?
                        .iter()
                        .filter(|r| {
                            is_heading_zero(r.beta1_deg)
                                && is_heading_zero(r.beta2_deg)
                                && r.period_s > 0.0
                        })
                        .map(|r| (r.period_s, r.i - 1, r.re * d_scale(r.i - 1))),
                    0.0,
                )
            }
            None => Vec::new(),
        };
        let rao = match t.rao_4 {
            Some(text) => {
                let f4 = format!("{}.4", t.stem);
                by_omega(
                    parse_response(&f4, text)?
                        .iter()
                        .filter(|r| is_heading_zero(r.beta_deg) && r.period_s > 0.0)
                        .map(|r| {
                            let s = if r.i > 3 { 1.0 / l } else { 1.0 };
                            (r.period_s, r.i - 1, Complex::new(r.re, r.im).scale(s))
                        }),
                    Complex::ZERO,
                )
            }
            None => Vec::new(),
        };

        Ok(HydroDatabase {
            name: t.stem.to_string(),
            units,
            omega_rad_s: finite.iter().map(|f| f.0).collect(),
            added_mass: finite.iter().map(|f| f.1).collect(),
            damping: finite.iter().map(|f| f.2).collect(),
            added_mass_zero: a_zero,
            added_mass_infinite,
            hydrostatic,
            mass: frc.mass,
            external_damping: frc.external_damping,
            external_stiffness: frc.external_stiffness,
            excitation,
            drift,
            rao,
        })
    }

    /// Linear interpolation of one entry of A or B at omega, clamped to the data range.
    pub fn interp_matrix(&self, which: &[Mat6], i: usize, j: usize, omega_rad_s: f64) -> f64 {
        interp(&self.omega_rad_s, |k| which[k][i][j], omega_rad_s)
    }
}

/// Piecewise-linear interpolation of y(k) on ascending xs, held constant outside.
pub(crate) fn interp(xs: &[f64], y: impl Fn(usize) -> f64, x: f64) -> f64 {
    let n = xs.len();
    if x <= xs[0] {
        return y(0);
    }
    if x >= xs[n - 1] {
        return y(n - 1);
    }
    let k = xs.partition_point(|&v| v <= x).max(1) - 1;
    let f = (x - xs[k]) / (xs[k + 1] - xs[k]);
    y(k) * (1.0 - f) + y(k + 1) * f
}
