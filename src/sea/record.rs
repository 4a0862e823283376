//! One labelled record: sea state + seed in, eta(t), surge, heave, pitch and line #1 tension out,
//! sampled every 0.2 s.
//!
//! Every simulation starts with the platform at rest at its static equilibrium in calm water and the sea
//! built up, as OrcaFlex does: the wave elevation is multiplied by OrcaFlex's ramp R = r^3 (6 r^2 - 15 r +
//! 10) over `build_up_s`, and every wave load (first-order excitation, Newman drift, drag kinematics) is
//! computed from that ramped sea, so the response depends on nothing before t = 0. Zero initial
//! conditions: the record is the first 200 s, build-up included (its eta starts from calm water).
//! Varying initial conditions (the paper's way): simulate `varying_start_s` (1,000 s, six surge periods)
//! plus the record, keep the last 200 s with time re-zeroed, and report the state at its start as the 6
//! initial conditions. `Simulator` holds everything computed once per platform (kernel, mooring table and
//! dynamic lines at rest, transfer functions on the wave grid, FFT plans).
use super::drift::newman_drift_force;
use super::excitation::drift_coefficient;
use super::excitation::ExcitationTable;
use super::fft::{Complex, FftPlan};
use super::mooring::{MooringConfig, MooringModel, MooringSystem};
use super::motion::{CumminsModel, DragElement, ForceHistory, InitialState};
use super::platform::HydroDatabase;
use super::spectrum::{SeaState, SpectrumOptions};
use super::waves::{
    synthesize_real_pair, WaveComponents, WaveGrid, OMEGA_MAX_RAD_S, OMEGA_MIN_RAD_S,
};
use super::SeaError;
use rand::SeedableRng;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InitialConditions {
    #[default]
    Zero,
    Varying,
}

/// Numerical and physical settings of the simulator; the defaults are the documented model.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SimConfig {
    /// Integration step (s), at most 0.05.
    pub dt_s: f64,
    /// Output interval (s), a multiple of dt (the dataset's 0.2 s).
    pub output_dt_s: f64,
    /// Output points per record (the dataset's nt = 1000).
    pub nt: usize,
    /// FFT length of the wave grid at dt: 32768 x 0.05 s = 1638.4 s, domega = 0.00383 rad/s.
    pub n_fft: usize,
    /// Retardation kernel truncation (s) and tap spacing (s, a multiple of dt).
    pub memory_s: f64,
    pub kernel_dtau_s: f64,
    /// Varying-IC records: simulated length and the start of the kept window (s).
    pub varying_total_s: f64,
    pub varying_start_s: f64,
    /// Duration (s) of the sea's build-up ramp from calm water (OrcaFlex's ramp function); 0 switches
    /// the sea on at once (every load steps on at t = 0, the pre-v2 behaviour). OrcaFlex's guidance is at
    /// least one wave period: 20 s covers the longest peak period of the paper's scatter table (17.4 s).
    pub build_up_s: f64,
    /// Wave-drift damping of slow surge by Aranha's formula from the .9 mean-drift coefficients.
    pub wave_drift_damping: bool,
    /// Morison drag coefficients of the hull members.
    pub hull_drag: HullDrag,
    /// Newman slow drift in surge.
    pub drift: bool,
    /// Newman slow drift also in heave and pitch. Off by default: the heave (22 s) and pitch (40 s)
    /// resonances sit at difference frequencies of 0.16-0.29 rad/s, where Newman's use of the
    /// diagonal T(w, w) for T(w, w + mu) is not justified (it is for surge, mu ~ 0.04 rad/s), and
    /// with it the nearly undamped heave resonance was driven to twice its wave-frequency RMS.
    pub drift_heave_pitch: bool,
    pub drag: bool,
    /// Drag on the velocity relative to the undisturbed wave kinematics (deep-water linear waves at
    /// each element); false: drag on the body velocity alone (pure damping, no drag excitation).
    pub drag_relative_velocity: bool,
    /// None: unmoored (free-floating) platform.
    pub mooring: Option<MooringConfig>,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            dt_s: 0.05,
            output_dt_s: 0.2,
            nt: 1000,
            n_fft: 32768,
            memory_s: 60.0,
            kernel_dtau_s: 0.4,
            varying_total_s: 1200.0,
            varying_start_s: 1000.0,
            build_up_s: 20.0,
            wave_drift_damping: true,
            hull_drag: HullDrag::default(),
            drift: true,
            drift_heave_pitch: false,
            drag: true,
            drag_relative_velocity: true,
            mooring: Some(MooringConfig::default()),
        }
    }
}

/// Drag coefficients of the MSS semisub's members (DNV-RP-C205: 1.0 for a post-critical circular
/// cylinder, 2.0 for a flat rectangular section with flow normal to its wide face).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HullDrag {
    /// The four columns (D 17.6 m), in surge.
    pub column_cd: f64,
    /// The pontoons' frontal area, in surge.
    pub pontoon_surge_cd: f64,
    /// The pontoons' 18 m face, in heave and pitch.
    pub pontoon_heave_cd: f64,
}

impl Default for HullDrag {
    fn default() -> Self {
        HullDrag {
            column_cd: 1.0,
            pontoon_surge_cd: 1.0,
            pontoon_heave_cd: 2.0,
        }
    }
}

/// OrcaFlex's ramp: R = r^3 (6 r^2 - 15 r + 10), r the fraction of the ramp done (zero first and second
/// derivatives at both ends). Source: Orcina, OrcaFlex help, "Dynamic analysis: Ramping".
pub fn orcaflex_ramp(r: f64) -> f64 {
    let r = r.clamp(0.0, 1.0);
    r * r * r * (6.0 * r * r - 15.0 * r + 10.0)
}

/// One record in SI-free dataset units: eta m, surge m, heave m, pitch deg, tension kN.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    pub eta_m: Vec<f64>,
    pub surge_m: Vec<f64>,
    pub heave_m: Vec<f64>,
    pub pitch_deg: Vec<f64>,
    pub tension_kn: Vec<f64>,
    /// surge m, heave m, pitch deg, then their rates (m/s, m/s, deg/s), at the record's t = 0.
    pub ic: [f64; 6],
    pub sea: SeaState,
}

#[derive(Debug, Clone)]
pub struct Simulator {
    pub db: HydroDatabase,
    pub config: SimConfig,
    pub model: CumminsModel,
    pub mooring: Option<MooringSystem>,
    pub grid: WaveGrid,
    coarse_plan: FftPlan,
    coarse_every: usize,
    table: ExcitationTable,
    /// Per drag element, the particle velocity along its direction per metre of wave amplitude
    /// on the component bins (empty when drag is off or on body velocity only).
    kinematics: Vec<Vec<Complex>>,
    output_every: usize,
    /// Aranha's wave-drift damping per unit amplitude squared on the component bins (N s/m / m^2).
    drift_damping: Vec<f64>,
}

impl Simulator {
    pub fn new(db: HydroDatabase, config: SimConfig) -> Result<Simulator, SeaError> {
        let output_every = (config.output_dt_s / config.dt_s).round() as usize;
        if output_every == 0
            || (output_every as f64 * config.dt_s - config.output_dt_s).abs() > 1e-9
        {
            return Err(SeaError::invalid(
                "output_dt_s",
                "must be a positive multiple of dt_s",
            ));
        }
        if !config.n_fft.is_power_of_two() || config.n_fft < 1024 {
            return Err(SeaError::invalid(
                "n_fft",
                format!("must be a power of two >= 1024, got {}", config.n_fft),
            ));
        }
        if config.nt < 2 {
            return Err(SeaError::invalid(
                "nt",
                format!("need at least 2 output points, got {}", config.nt),
            ));
        }
        if !(config.memory_s >= config.kernel_dtau_s && config.memory_s.is_finite()) {
            return Err(SeaError::invalid(
                "memory_s",
                format!(
                    "the kernel memory {} s must be at least one tap ({} s)",
                    config.memory_s, config.kernel_dtau_s
                ),
            ));
        }
        let grid = WaveGrid {
            dt_s: config.dt_s,
            n_fft: config.n_fft,
        };
        let needed = config
            .varying_total_s
            .max(config.nt as f64 * config.output_dt_s);
        if grid.period_s() <= needed || grid.domega_rad_s() > 0.005 {
            return Err(SeaError::invalid(
                "n_fft",
                format!(
                    "the wave grid repeats every {:.0} s (domega {:.4} rad/s); it must exceed the {needed:.0} s simulated and give domega <= 0.005",
                    grid.period_s(),
                    grid.domega_rad_s()
                ),
            ));
        }
        if config.varying_start_s + config.nt as f64 * config.output_dt_s
            > config.varying_total_s + 1e-9
        {
            return Err(SeaError::invalid(
                "varying_start_s",
                "the kept window must end within varying_total_s",
            ));
        }
        if !(config.build_up_s.is_finite() && (0.0..=600.0).contains(&config.build_up_s)) {
            return Err(SeaError::invalid(
                "build_up_s",
                format!("expected 0 to 600 s, got {}", config.build_up_s),
            ));
        }
        let longest = config
            .varying_total_s
            .max(config.nt as f64 * config.output_dt_s);
        if longest + 2.0 * config.build_up_s + 2.0 * WRAP_MARGIN_S > grid.period_s() {
            return Err(SeaError::invalid(
                "varying_total_s",
                format!(
                    "{longest:.0} s simulated plus the build-up and fade-out ({:.0} s) must fit in the wave grid's period of {:.0} s",
                    2.0 * config.build_up_s + 2.0 * WRAP_MARGIN_S,
                    grid.period_s()
                ),
            ));
        }
        for (name, cd) in [
            ("hull_drag.column_cd", config.hull_drag.column_cd),
            (
                "hull_drag.pontoon_surge_cd",
                config.hull_drag.pontoon_surge_cd,
            ),
            (
                "hull_drag.pontoon_heave_cd",
                config.hull_drag.pontoon_heave_cd,
            ),
        ] {
            if !(cd.is_finite() && (0.0..=10.0).contains(&cd)) {
                return Err(SeaError::invalid(
                    name,
                    format!("expected 0 to 10, got {cd}"),
                ));
            }
        }
        let drag = if config.drag {
            DragElement::mss_semisub_with(&config.hull_drag)
        } else {
            Vec::new()
        };
        let model = CumminsModel::new(
            &db,
            config.dt_s,
            config.kernel_dtau_s,
            config.memory_s,
            drag,
        )?;
        let mooring = match &config.mooring {
            Some(m) => {
                let sys = MooringSystem::new(m.clone(), db.units.rho_kg_m3, db.units.g_m_s2)?;
                Some(match m.model {
                    MooringModel::QuasiStatic => sys,
                    MooringModel::Dynamic => {
                        sys.with_dynamic_lines(db.units.rho_kg_m3, db.units.g_m_s2, config.dt_s)?
                    }
                })
            }
            None => None,
        };
        let dw = grid.domega_rad_s();
        let first_bin = (OMEGA_MIN_RAD_S / dw).ceil() as usize;
        let last_bin = (OMEGA_MAX_RAD_S / dw).floor() as usize;
        let table = ExcitationTable::new(&db, first_bin, last_bin + 1 - first_bin, dw);
        // Aranha (1994, J. Fluid Mech. 275): wave-drift damping of slow surge in deep water, head seas,
        // per unit amplitude squared B(w) = (w/g) [4 D(w) + w D'(w)], D the surge mean-drift coefficient.
        let drift_damping = (first_bin..=last_bin)
            .map(|k| {
                let w = k as f64 * dw;
                let h = 0.5 * dw;
                let d = drift_coefficient(&db, w)[0];
                let slope = (drift_coefficient(&db, w + h)[0] - drift_coefficient(&db, w - h)[0])
                    / (2.0 * h);
                w / db.units.g_m_s2 * (4.0 * d + w * slope)
            })
            .collect();
        // Airy deep water (the database is infinite depth), waves toward +x:
        // u = Re{omega e^{kz} e^{-ikx} a e^{i omega t}}, w = Re{i omega e^{kz} e^{-ikx} a e^{i omega t}}
        let g = db.units.g_m_s2;
        let kinematics = if config.drag && config.drag_relative_velocity {
            model
                .drag
                .iter()
                .map(|e| {
                    (first_bin..=last_bin)
                        .map(|k| {
                            let w = k as f64 * dw;
                            let kw = w * w / g;
                            let c =
                                Complex::from_polar(w * (kw * e.z_m.min(0.0)).exp(), -kw * e.x_m);
                            if e.vertical {
                                c.times_i()
                            } else {
                                c
                            }
                        })
                        .collect()
                })
                .collect()
        } else {
            Vec::new()
        };
        // signals are synthesised on the output grid (same period, n_fft / output_every points)
        let coarse_every = output_every;
        if !(config.n_fft / coarse_every).is_power_of_two() {
            return Err(SeaError::invalid(
                "output_dt_s",
                "n_fft / (output_dt / dt) must be a power of two",
            ));
        }
        Ok(Simulator {
            coarse_plan: FftPlan::new(config.n_fft / coarse_every),
            coarse_every,
            db,
            config,
            model,
            mooring,
            grid,
            table,
            kinematics,
            output_every,
            drift_damping,
        })
    }

    /// Wave-drift damping of surge (N s/m) of a sea with these components (at full build-up): Aranha's
    /// B(w) summed over the components, B11 = sum |a_n|^2 B(w_n) (= 2 int S B dw); zero when switched
    /// off or when the sum is negative (it is positive for the paper's sea states).
    pub fn wave_drift_damping_n_s_m(&self, comps: &WaveComponents) -> f64 {
        if !self.config.wave_drift_damping || self.db.drift.is_empty() {
            return 0.0;
        }
        let off = comps.first_bin as isize - self.table.first_bin as isize;
        let b: f64 = comps
            .amplitude
            .iter()
            .enumerate()
            .filter_map(|(i, a)| {
                let j = i as isize + off;
                (j >= 0)
                    .then(|| self.drift_damping.get(j as usize))
                    .flatten()
                    .map(|bd| a.norm_sqr() * bd)
            })
            .sum();
        b.max(0.0)
    }

    /// The build-up window on the output grid over one wave-grid period: OrcaFlex's ramp from 0 to 1
    /// over `build_up_s`, 1 until `WRAP_MARGIN_S` after the simulation's end, then down to 0 again and 0
    /// to the end of the period, so the periodic grid's wrap-around puts calm water before t = 0.
    fn build_up_window(&self, simulated_s: f64) -> Vec<f64> {
        let n = self.coarse_plan.len();
        let dt = self.config.output_dt_s;
        let tb = self.config.build_up_s;
        let fade = simulated_s + WRAP_MARGIN_S;
        (0..n)
            .map(|j| {
                let t = j as f64 * dt;
                if t <= fade {
                    if tb > 0.0 {
                        orcaflex_ramp(t / tb)
                    } else {
                        1.0
                    }
                } else if tb > 0.0 {
                    1.0 - orcaflex_ramp((t - fade) / tb)
                } else {
                    0.0
                }
            })
            .collect()
    }

    /// The components of the built-up sea: eta synthesised over one period, multiplied by the build-up
    /// window, transformed back, and kept on the band of the original components (the window's leakage
    /// outside 0.05-4 rad/s is below 1e-4 of the variance for build-ups of 10 s and more).
    pub fn built_up_components(&self, comps: &WaveComponents, simulated_s: f64) -> WaveComponents {
        if self.config.build_up_s <= 0.0 {
            return comps.clone();
        }
        self.windowed_components(comps, None, simulated_s)
    }

    /// `comps` synthesised over one period, the part after output sample `end` replaced by `other`'s sea
    /// conditioned on the 100 s up to `end` (when given), multiplied by the build-up window and
    /// transformed back onto the band of `comps`.
    fn windowed_components(
        &self,
        comps: &WaveComponents,
        other: Option<(&WaveComponents, usize)>,
        simulated_s: f64,
    ) -> WaveComponents {
        let n = self.coarse_plan.len();
        let mut buf = vec![Complex::ZERO; n];
        let mut eta = vec![0.0; n];
        let mut alt = vec![0.0; n];
        let zeros = vec![Complex::ZERO; comps.amplitude.len()];
        synthesize_real_pair(
            &self.coarse_plan,
            comps.first_bin,
            &comps.amplitude,
            other.map_or(&zeros[..], |(o, _)| &o.amplitude[..]),
            &mut buf,
            &mut eta,
            &mut alt,
        );
        if let Some((_, end)) = other {
            // R(t_j) = sum |a|^2 / 2 cos(w t_j): the sea's autocovariance on the grid's lags
            let power: Vec<Complex> = comps
                .amplitude
                .iter()
                .map(|a| Complex::new(0.5 * a.norm_sqr(), 0.0))
                .collect();
            let mut cov = vec![0.0; n];
            let mut unused = vec![0.0; n];
            synthesize_real_pair(
                &self.coarse_plan,
                comps.first_bin,
                &power,
                &zeros,
                &mut buf,
                &mut cov,
                &mut unused,
            );
            super::ceiling::splice_conditioned(&mut eta, &alt, end, &cov, self.config.output_dt_s);
        }
        let window = self.build_up_window(simulated_s);
        for (z, (e, w)) in buf.iter_mut().zip(eta.iter().zip(&window)) {
            *z = Complex::new(e * w, 0.0);
        }
        self.coarse_plan.forward_unscaled(&mut buf);
        // eta_j = Re sum_k A_k e^{i w_k t_j} with A_k = 2 E_k / n on 0 < k < n/2
        let amplitude = (0..comps.amplitude.len())
            .map(|i| buf[comps.first_bin + i].scale(2.0 / n as f64))
            .collect();
        WaveComponents {
            domega_rad_s: comps.domega_rad_s,
            first_bin: comps.first_bin,
            amplitude,
        }
    }

    /// The shipped MSS semisub with the default model.
    pub fn mss_default() -> Result<Simulator, SeaError> {
        Simulator::new(HydroDatabase::mss_semisub()?, SimConfig::default())
    }

    /// Wave components of a record: the seed alone fixes the phases.
    pub fn components(&self, sea: &SeaState, seed: u64) -> WaveComponents {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        WaveComponents::random(sea, self.grid.domega_rad_s(), &mut rng)
    }

    /// Wave elevation on the output grid (every `output_dt_s`) and the total wave force (first
    /// order + Newman drift) on the integration grid, for `n_steps` steps.
    ///
    /// Every signal is synthesised exactly by FFT on the output grid (0.2 s, Nyquist 15.7 rad/s,
    /// well above the 4 rad/s band), then the forces are carried to the 0.05 s steps by 4-point
    /// cubic Lagrange interpolation: the excitation is zero above 2.5 rad/s, where the cubic's
    /// error is below 2e-4 of the amplitude (omega h = 0.5 rad per sample).
    pub fn wave_forcing(&self, comps: &WaveComponents, n_steps: usize) -> (Vec<f64>, ForceHistory) {
        let nc = self.coarse_plan.len();
        let every = self.coarse_every;
        let mut buf = vec![Complex::ZERO; nc];
        let a = &comps.amplitude;
        let t = &self.table;
        let xa = |d: usize| -> Vec<Complex> {
            a.iter().zip(&t.force).map(|(ai, x)| x[d] * *ai).collect()
        };
        // one full period, so the cubic's node before t = 0 is the periodic value at the end
        let n_coarse = nc;
        let mut eta = vec![0.0; n_coarse];
        let mut coarse: [Vec<f64>; 3] = std::array::from_fn(|_| vec![0.0; n_coarse]);
        {
            let (c0, rest) = coarse.split_at_mut(1);
            let (c1, c2) = rest.split_at_mut(1);
            synthesize_real_pair(
                &self.coarse_plan,
                comps.first_bin,
                a,
                &xa(0),
                &mut buf,
                &mut eta,
                &mut c0[0],
            );
            synthesize_real_pair(
                &self.coarse_plan,
                comps.first_bin,
                &xa(1),
                &xa(2),
                &mut buf,
                &mut c1[0],
                &mut c2[0],
            );
        }
        if self.config.drift && !self.db.drift.is_empty() {
            let mut drift = vec![0.0; n_coarse];
            let modes = if self.config.drift_heave_pitch { 3 } else { 1 };
            for (d, cd) in coarse.iter_mut().enumerate().take(modes) {
                let coeff: Vec<f64> = t.drift.iter().map(|c| c[d]).collect();
                newman_drift_force(
                    &self.coarse_plan,
                    comps.first_bin,
                    a,
                    &coeff,
                    &mut buf,
                    &mut drift,
                );
                for (c, q) in cd.iter_mut().zip(&drift) {
                    *c += q;
                }
            }
        }
        let len = n_steps + 1;
        let f: [Vec<f64>; 3] = std::array::from_fn(|d| cubic_to_steps(&coarse[d], every, len));
        let mut fluid_velocity = Vec::with_capacity(self.kinematics.len());
        for pair in self.kinematics.chunks(2) {
            let ca: Vec<Complex> = a.iter().zip(&pair[0]).map(|(ai, t)| *t * *ai).collect();
            let cb: Vec<Complex> = match pair.get(1) {
                Some(p1) => a.iter().zip(p1).map(|(ai, t)| *t * *ai).collect(),
                None => vec![Complex::ZERO; a.len()],
            };
            let (mut s1, mut s2) = (vec![0.0; nc], vec![0.0; nc]);
            synthesize_real_pair(
                &self.coarse_plan,
                comps.first_bin,
                &ca,
                &cb,
                &mut buf,
                &mut s1,
                &mut s2,
            );
            fluid_velocity.push(cubic_to_steps(&s1, every, len));
            if pair.len() == 2 {
                fluid_velocity.push(cubic_to_steps(&s2, every, len));
            }
        }
        (
            eta,
            ForceHistory {
                force: f,
                fluid_velocity,
                surge_damping_n_s_m: Vec::new(),
            },
        )
    }

    /// Simulates one record of sea state (hs, tz) with the given seed.
    pub fn record(
        &self,
        hs_m: f64,
        tz_s: f64,
        seed: u64,
        initial: InitialConditions,
        spectrum: &SpectrumOptions,
    ) -> Result<Record, SeaError> {
        self.record_with(hs_m, tz_s, seed, None, initial, spectrum)
    }

    /// The record of `seed` with another future: the same sea up to the record's last sample, after it
    /// the sea of `other_seed` conditioned on the record's last 100 s (`ceiling::splice_conditioned`), so
    /// the waves after the record are a second draw from their distribution given the record. Its eta
    /// and the motion it drives up to the record's end differ from `record`'s only through the
    /// excitation's non-causal reach into the future (and the band-limiting of the splice: under 1e-3 of
    /// eta's norm at Tz 8.5 s, up to 4e-3 at Tz 13.5 s). `sea::ceiling` uses the pair to bound what any model of the record can predict.
    pub fn record_with_other_future(
        &self,
        hs_m: f64,
        tz_s: f64,
        seed: u64,
        other_seed: u64,
        initial: InitialConditions,
        spectrum: &SpectrumOptions,
    ) -> Result<Record, SeaError> {
        self.record_with(hs_m, tz_s, seed, Some(other_seed), initial, spectrum)
    }

    fn record_with(
        &self,
        hs_m: f64,
        tz_s: f64,
        seed: u64,
        other_seed: Option<u64>,
        initial: InitialConditions,
        spectrum: &SpectrumOptions,
    ) -> Result<Record, SeaError> {
        let sea = SeaState::from_hs_tz(hs_m, tz_s, spectrum)?;
        let full = self.components(&sea, seed);
        let every = self.output_every;
        let start_step = match initial {
            InitialConditions::Zero => 0,
            InitialConditions::Varying => {
                (self.config.varying_start_s / self.config.dt_s).round() as usize
            }
        };
        let n_steps = start_step + (self.config.nt - 1) * every;
        let simulated_s = n_steps as f64 * self.config.dt_s;
        let comps = match other_seed {
            None => self.built_up_components(&full, simulated_s),
            Some(s) => {
                let other = self.components(&sea, s);
                let end = start_step / every + self.config.nt - 1;
                self.windowed_components(&full, Some((&other, end)), simulated_s)
            }
        };
        let (eta, mut force) = self.wave_forcing(&comps, n_steps);
        let b11 = self.wave_drift_damping_n_s_m(&full);
        if b11 > 0.0 {
            // the damping builds up with the sea's variance, R^2
            let tb = self.config.build_up_s;
            force.surge_damping_n_s_m = (0..=n_steps)
                .map(|j| {
                    let r = if tb > 0.0 {
                        orcaflex_ramp(j as f64 * self.config.dt_s / tb)
                    } else {
                        1.0
                    };
                    b11 * r * r
                })
                .collect();
        }
        let hist = self
            .model
            .simulate(
                &force,
                self.mooring.as_ref(),
                InitialState::default(),
                n_steps,
                every,
            )
            .map_err(|e| match e {
                SeaError::NonFinite { t_s, .. } => SeaError::NonFinite {
                    index: 0,
                    hs: hs_m,
                    tz: tz_s,
                    seed: seed as i64,
                    t_s,
                },
                other => other,
            })?;
        let k0 = start_step / every;
        let nt = self.config.nt;
        let window =
            |v: &Vec<f64>, s: f64| v[k0..k0 + nt].iter().map(|q| q * s).collect::<Vec<f64>>();
        let deg = 180.0 / std::f64::consts::PI;
        let tension_kn = if hist.tension_n.is_empty() {
            vec![0.0; nt]
        } else {
            window(&hist.tension_n, 1e-3)
        };
        let rec = Record {
            eta_m: eta[k0..k0 + nt].to_vec(),
            surge_m: window(&hist.x[0], 1.0),
            heave_m: window(&hist.x[1], 1.0),
            pitch_deg: window(&hist.x[2], deg),
            tension_kn,
            ic: [
                hist.x[0][k0],
                hist.x[1][k0],
                hist.x[2][k0] * deg,
                hist.v[0][k0],
                hist.v[1][k0],
                hist.v[2][k0] * deg,
            ],
            sea,
        };
        Ok(rec)
    }
}

/// Calm water kept between the end of the simulation's window (plus this margin, for the excitation's
/// non-causal impulse response) and the wrap-around of the periodic wave grid (s).
const WRAP_MARGIN_S: f64 = 100.0;

/// Samples `len` integration steps (every `every`-th is a node) from one full period of a
/// periodic signal on the coarse grid, by 4-point cubic Lagrange interpolation.
fn cubic_to_steps(c: &[f64], every: usize, len: usize) -> Vec<f64> {
    let nc = c.len();
    // Lagrange weights on nodes -1, 0, 1, 2 for each sub-step position s = r / every
    let weights: Vec<[f64; 4]> = (0..every)
        .map(|r| {
            let s = r as f64 / every as f64;
            [
                -s * (s - 1.0) * (s - 2.0) / 6.0,
                (s + 1.0) * (s - 1.0) * (s - 2.0) / 2.0,
                -(s + 1.0) * s * (s - 2.0) / 2.0,
                (s + 1.0) * s * (s - 1.0) / 6.0,
            ]
        })
        .collect();
    let mut out = Vec::with_capacity(len);
    for j in 0..len {
        let (q, r) = (j / every, j % every);
        let nodes = if q >= 1 && q + 2 < nc {
            [c[q - 1], c[q], c[q + 1], c[q + 2]]
        } else {
            // wrap around the period (the node before t = 0 is the value at the end)
            [
                c[(q + nc - 1) % nc],
                c[q % nc],
                c[(q + 1) % nc],
                c[(q + 2) % nc],
            ]
        };
        if r == 0 {
            out.push(nodes[1]);
            continue;
        }
        let w = &weights[r];
        out.push(w[0] * nodes[0] + w[1] * nodes[1] + w[2] * nodes[2] + w[3] * nodes[3]);
    }
    out
}
