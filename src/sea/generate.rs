//! Dataset generation, the library side of `seakeep simulate`: a serde request (explicit sea states or
//! a paper case recipe), records simulated in parallel with rayon, each seeded from (base seed, record
//! index) so the bytes do not depend on the thread count, assembled into `crate::dataset::Dataset`.
use super::cases::{case_recipe_with, SeaStateCount};
use super::lumped::{LumpedLine, LumpedLineConfig};
use super::mooring::{MooringConfig, MooringModel};
use super::platform::HydroDatabase;
use super::record::{HullDrag, InitialConditions, SimConfig, Simulator};
use super::spectrum::SpectrumOptions;
use super::SeaError;
use crate::dataset::{
    Dataset, Response, SplitFractions, SPLIT_TEST, SPLIT_TRAIN, SPLIT_VALIDATION,
};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Largest dataset one request may ask for (100k records x 1000 points x 5 arrays x 4 B = 2 GB).
pub const MAX_RECORDS: usize = 100_000;

fn default_scale() -> f64 {
    1.0
}

#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CaseRequest {
    /// 1..=10 (1-5 zero initial conditions, 6-10 varying).
    pub case: u8,
    /// Sets the case-1/6 sizes (they differ per response); all four responses are simulated.
    pub response: Response,
    /// Shrinks every count (0 < scale <= 1) for quick runs.
    #[serde(default = "default_scale")]
    pub scale: f64,
    /// At least this many validation and this many test records (at most the full case's), so a scaled
    /// case still has a test set worth the name; 0 keeps the scaled counts.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub min_eval: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The simulator's revision: 2 builds the sea up from calm water, integrates dynamic mooring lines and
/// damps slow drift by Aranha's wave-drift damping (1 switched the sea on at t = 0 with quasi-static lines).
/// Recorded with every generated dataset, so data of different revisions never mix.
pub const SIMULATOR_REVISION: u32 = 2;

/// The physical model's options; the defaults are the documented model (docs/simulator.md). Unknown
/// fields are refused.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimOptions {
    /// "dynamic" (lumped-mass lines, the default) or "quasi-static" (catenaries).
    pub mooring: MooringModel,
    /// Build-up ramp of the sea from calm water (s); 0 switches the sea on at t = 0.
    pub build_up_s: f64,
    /// Varying initial conditions: seconds simulated before the record's window.
    pub warm_up_s: f64,
    /// Aranha's wave-drift damping of slow surge.
    pub wave_drift_damping: bool,
    /// Morison drag coefficients of the hull.
    pub hull_drag: HullDrag,
    /// Discretisation and coefficients of the dynamic lines.
    pub line: LumpedLineConfig,
    /// Top tension of every line at rest, kN: sets the anchors' radius, hence the mooring's stiffness
    /// (a platform variant). Left out of the provenance when it is the default, so the options of
    /// datasets made before it existed read the same.
    #[serde(skip_serializing_if = "is_default_pretension")]
    pub pretension_kn: f64,
}

fn is_default_pretension(kn: &f64) -> bool {
    *kn == MooringConfig::default().pretension_n / 1e3
}

impl Default for SimOptions {
    fn default() -> Self {
        let c = SimConfig::default();
        SimOptions {
            mooring: MooringModel::default(),
            build_up_s: c.build_up_s,
            warm_up_s: c.varying_start_s,
            wave_drift_damping: c.wave_drift_damping,
            hull_drag: c.hull_drag,
            line: LumpedLineConfig::default(),
            pretension_kn: MooringConfig::default().pretension_n / 1e3,
        }
    }
}

impl SimOptions {
    /// The simulator configuration these options give, checked: every range error names its field
    /// (`options.build_up_s`, `options.line.dt_s`, ...), and dynamic lines whose step would be unstable
    /// are refused here, before anything is simulated.
    pub fn to_config(&self) -> Result<SimConfig, SeaError> {
        let base = SimConfig::default();
        let record_s = base.nt as f64 * base.output_dt_s;
        if !(self.build_up_s.is_finite() && (0.0..=100.0).contains(&self.build_up_s)) {
            return Err(SeaError::invalid(
                "options.build_up_s",
                format!("expected 0 to 100 s, got {}", self.build_up_s),
            ));
        }
        // the wave grid (1638.4 s) must hold the simulation, the build-up, the fade-out and margins
        let max_warm = 1200.0 - 2.0 * self.build_up_s;
        if !(self.warm_up_s.is_finite()
            && self.warm_up_s >= 100.0_f64.max(self.build_up_s)
            && self.warm_up_s <= max_warm)
        {
            return Err(SeaError::invalid(
                "options.warm_up_s",
                format!(
                    "expected {:.0} to {max_warm:.0} s (after the build-up, within the wave grid), got {}",
                    100.0_f64.max(self.build_up_s),
                    self.warm_up_s
                ),
            ));
        }
        for (name, cd) in [
            ("column_cd", self.hull_drag.column_cd),
            ("pontoon_surge_cd", self.hull_drag.pontoon_surge_cd),
            ("pontoon_heave_cd", self.hull_drag.pontoon_heave_cd),
        ] {
            if !(cd.is_finite() && (0.0..=10.0).contains(&cd)) {
                return Err(SeaError::invalid(
                    &format!("options.hull_drag.{name}"),
                    format!("expected 0 to 10, got {cd}"),
                ));
            }
        }
        let mooring = MooringConfig {
            model: self.mooring,
            dynamic: self.line.clone(),
            pretension_n: self.pretension_kn * 1e3,
            ..MooringConfig::default()
        };
        // the 1025 kg/m3 and 9.81 m/s2 of the hydrodynamic database (as for the line check below)
        let (lo, hi) = mooring.pretension_range_n(1025.0, 9.81)?;
        let hi = hi.min(mooring.mbl_n);
        if !(self.pretension_kn.is_finite()
            && self.pretension_kn * 1e3 >= lo
            && self.pretension_kn * 1e3 <= hi)
        {
            return Err(SeaError::invalid(
                "options.pretension_kn",
                format!(
                    "expected {:.0} to {:.0} kN (what the 1700 m chain can hold at rest in 234 m of water, at most its MBL), got {}",
                    (lo / 1e3).ceil(),
                    (hi / 1e3).floor(),
                    self.pretension_kn
                ),
            ));
        }
        if self.mooring == MooringModel::Dynamic {
            // the line's own checks (ranges, stability bound of its step) without solving its statics
            let spec = mooring.line_spec(1025.0, 9.81);
            let line = LumpedLine::new(spec, &self.line, [0.0, 0.0, -mooring.water_depth_m])?;
            line.step_for(&self.line, base.dt_s)?;
        }
        Ok(SimConfig {
            varying_start_s: self.warm_up_s,
            varying_total_s: self.warm_up_s + record_s,
            build_up_s: self.build_up_s,
            wave_drift_damping: self.wave_drift_damping,
            hull_drag: self.hull_drag,
            mooring: Some(mooring),
            ..base
        })
    }

    /// What a dataset records about the simulator that made it: revision, crate version, platform and
    /// these options (the `simulator` of a generated dataset's summary and NPZ).
    pub fn provenance(&self) -> serde_json::Value {
        serde_json::json!({
            "name": "seakeep",
            "revision": SIMULATOR_REVISION,
            "version": env!("CARGO_PKG_VERSION"),
            "platform": "mss-semisub",
            "options": self,
        })
    }
}

/// What to simulate. Exactly one of `sea_states` (non-empty) and `case` must be given, e.g.
/// `{"sea_states": [{"hs": 5.5, "tz": 13.5, "count": 100}], "initial": "varying", "seed": 7}` or
/// `{"case": {"case": 3, "response": "surge", "scale": 0.1}, "seed": 1}`.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulateRequest {
    #[serde(default)]
    pub sea_states: Vec<SeaStateCount>,
    #[serde(default)]
    pub case: Option<CaseRequest>,
    /// Zero (default) or varying; for a case it is implied by the case number and must agree.
    #[serde(default)]
    pub initial: Option<InitialConditions>,
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub spectrum: SpectrumOptions,
    /// Only for explicit sea states: assign a split per record, of each sea state's records the
    /// fractions given to validation and test, the last ones testing (cases always carry theirs).
    #[serde(default)]
    pub split: Option<SplitFractions>,
    /// The physical model's options (mooring model, build-up, damping); defaults when absent.
    #[serde(default)]
    pub options: SimOptions,
}

/// One record to simulate.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Planned {
    hs: f64,
    tz: f64,
    split: Option<u8>,
}

/// Per-record seed from (base seed, index): SplitMix64 of both, kept non-negative so it fits the
/// dataset's i64 `seed` array and re-seeds the same record.
pub fn record_seed(base: u64, index: usize) -> u64 {
    let mut z = base
        ^ (index as u64)
            .wrapping_add(1)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    (z ^ (z >> 31)) & (i64::MAX as u64)
}

fn plan(req: &SimulateRequest) -> Result<(Vec<Planned>, InitialConditions, bool), SeaError> {
    match (&req.case, req.sea_states.is_empty()) {
        (Some(_), false) => Err(SeaError::invalid(
            "request",
            "give either sea_states or case, not both",
        )),
        (None, true) => Err(SeaError::invalid(
            "request",
            "give sea_states (non-empty) or case",
        )),
        (Some(c), true) => {
            if req.split.is_some() {
                return Err(SeaError::invalid(
                    "split",
                    "a case carries its own train/validation/test split",
                ));
            }
            let r = case_recipe_with(c.case, c.response, c.scale, c.min_eval)?;
            if let Some(i) = req.initial {
                if i != r.initial {
                    return Err(SeaError::invalid(
                        "initial",
                        format!(
                            "case {} uses {:?} initial conditions, the request asked for {i:?}",
                            c.case, r.initial
                        ),
                    ));
                }
            }
            let mut out = Vec::new();
            for s in &r.train {
                out.extend((0..s.count).map(|_| Planned {
                    hs: s.hs,
                    tz: s.tz,
                    split: Some(SPLIT_TRAIN),
                }));
            }
            let (mut nv, mut nt) = (r.sizes.validation, r.sizes.test);
            for s in &r.held_out {
                for _ in 0..s.count {
                    let split = if nv > 0 {
                        nv -= 1;
                        SPLIT_VALIDATION
                    } else {
                        nt = nt.saturating_sub(1);
                        SPLIT_TEST
                    };
                    out.push(Planned {
                        hs: s.hs,
                        tz: s.tz,
                        split: Some(split),
                    });
                }
            }
            Ok((out, r.initial, true))
        }
        (None, false) => {
            if let Some(f) = req.split {
                if !(f.validation >= 0.0 && f.test >= 0.0 && f.validation + f.test < 1.0) {
                    return Err(SeaError::invalid(
                        "split",
                        format!(
                            "need validation, test >= 0 and their sum < 1, got {} and {}",
                            f.validation, f.test
                        ),
                    ));
                }
            }
            // Counted before the plan is built: a request for 10^15 records must not allocate them.
            let requested = req
                .sea_states
                .iter()
                .fold(0usize, |n, s| n.saturating_add(s.count));
            if requested > MAX_RECORDS {
                return Err(SeaError::invalid(
                    "request",
                    format!("{requested} records requested, at most {MAX_RECORDS}"),
                ));
            }
            let mut out = Vec::new();
            for (k, s) in req.sea_states.iter().enumerate() {
                if s.count == 0 {
                    return Err(SeaError::invalid(
                        &format!("sea_states[{k}].count"),
                        "must be at least 1",
                    ));
                }
                let (nv, nte) = match req.split {
                    Some(f) => (
                        (s.count as f64 * f.validation).round() as usize,
                        (s.count as f64 * f.test).round() as usize,
                    ),
                    None => (0, 0),
                };
                let ntr = s.count.saturating_sub(nv + nte);
                for i in 0..s.count {
                    let split = req.split.map(|_| {
                        if i < ntr {
                            SPLIT_TRAIN
                        } else if i < ntr + nv {
                            SPLIT_VALIDATION
                        } else {
                            SPLIT_TEST
                        }
                    });
                    out.push(Planned {
                        hs: s.hs,
                        tz: s.tz,
                        split,
                    });
                }
            }
            Ok((out, req.initial.unwrap_or_default(), req.split.is_some()))
        }
    }
}

/// Simulates the request on the shipped MSS semisub with the default model.
/// `progress(done, total)` is called after each record from worker threads (two threads' calls can
/// arrive out of order: show the largest `done` seen); setting `cancel` stops the run with
/// `SeaError::Cancelled` before the next record starts. Uses the current rayon pool.
pub fn generate(
    req: &SimulateRequest,
    progress: &(dyn Fn(usize, usize) + Sync),
    cancel: &AtomicBool,
) -> Result<Dataset, SeaError> {
    planned_records(req)?;
    let sim = Simulator::new(HydroDatabase::mss_semisub()?, req.options.to_config()?)?;
    generate_with(&sim, req, progress, cancel)
}

/// Same as `generate` with a caller-built simulator (another platform or model settings).
pub fn generate_with(
    sim: &Simulator,
    req: &SimulateRequest,
    progress: &(dyn Fn(usize, usize) + Sync),
    cancel: &AtomicBool,
) -> Result<Dataset, SeaError> {
    let (planned, initial, with_split) = plan(req)?;
    let total = planned.len();
    if total > MAX_RECORDS {
        return Err(SeaError::invalid(
            "request",
            format!("{total} records requested, at most {MAX_RECORDS}"),
        ));
    }
    // validate every sea state before spending time on any
    for p in &planned {
        super::spectrum::SeaState::from_hs_tz(p.hs, p.tz, &req.spectrum)?;
    }
    let done = AtomicUsize::new(0);
    let records = planned
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            if cancel.load(Ordering::Relaxed) {
                return Err(SeaError::Cancelled);
            }
            let seed = record_seed(req.seed, i);
            let rec = sim
                .record(p.hs, p.tz, seed, initial, &req.spectrum)
                .map_err(|e| match e {
                    SeaError::NonFinite {
                        hs, tz, seed, t_s, ..
                    } => SeaError::NonFinite {
                        index: i,
                        hs,
                        tz,
                        seed,
                        t_s,
                    },
                    other => other,
                })?;
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            Ok((seed, rec))
        })
        .collect::<Result<Vec<_>, SeaError>>()?;
    let nt = sim.config.nt;
    let f32s = |f: &dyn Fn(&super::record::Record) -> &Vec<f64>| -> Vec<f32> {
        records
            .iter()
            .flat_map(|(_, r)| f(r).iter().map(|v| *v as f32))
            .collect()
    };
    let mut responses = BTreeMap::new();
    responses.insert(Response::Surge, f32s(&|r| &r.surge_m));
    responses.insert(Response::Heave, f32s(&|r| &r.heave_m));
    responses.insert(Response::Pitch, f32s(&|r| &r.pitch_deg));
    responses.insert(Response::Tension, f32s(&|r| &r.tension_kn));
    Ok(Dataset {
        t: (0..nt).map(|k| k as f64 * sim.config.output_dt_s).collect(),
        eta: f32s(&|r| &r.eta_m),
        responses,
        ic: records
            .iter()
            .flat_map(|(_, r)| r.ic.iter().map(|v| *v as f32))
            .collect(),
        hs: planned.iter().map(|p| p.hs).collect(),
        tz: planned.iter().map(|p| p.tz).collect(),
        seed: records.iter().map(|(s, _)| *s as i64).collect(),
        split: with_split.then(|| {
            planned
                .iter()
                .map(|p| p.split.unwrap_or(SPLIT_TRAIN))
                .collect()
        }),
    })
}

/// Checks a request without simulating anything and returns how many records it would make: the API
/// refuses a bad request at submission rather than in the worker.
pub fn planned_records(req: &SimulateRequest) -> Result<usize, SeaError> {
    req.options.to_config()?;
    let (planned, _, _) = plan(req)?;
    if planned.len() > MAX_RECORDS {
        return Err(SeaError::invalid(
            "request",
            format!("{} records requested, at most {MAX_RECORDS}", planned.len()),
        ));
    }
    for p in &planned {
        super::spectrum::SeaState::from_hs_tz(p.hs, p.tz, &req.spectrum)?;
    }
    Ok(planned.len())
}
