//! Extreme-tension assessment jobs: for a platform and a sea state, synthesise each seed's waves over
//! the duration (`long_sea`), predict line #1 tension window by window with the platform's tension
//! model(s), and return the short-term statistics (`extremes`). With `compare_simulator` the job also
//! runs the simulator on the same seeds and reports the same statistics and their difference.
//!
//! Windows: the first is the record's first nt samples from rest (as the models were trained); each
//! next window ends `stride` (nt / 2) samples later and gives its last `stride` samples. Varying-IC
//! platforms start each window from the motions predicted earlier for its first sample (as a stream
//! does), so they need surge, heave and pitch models. A multi-response model answers for each of its
//! responses through that response's output channel (`Member`).

use std::rc::Rc;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::long_sea;
use super::worker::{JobContext, JobOutcome};
use crate::dataset::Response;
use crate::operators::{self, TrainedModel};
use crate::sea::{SeaState, SpectrumOptions};

/// Default minimum breaking load of line #1 (kN).
pub const DEFAULT_MBL_KN: f64 = 7200.0;
pub const MAX_SEEDS: usize = 50;

fn default_duration() -> f64 {
    3.0 * 3600.0
}
fn default_seeds() -> Vec<u64> {
    vec![1]
}
fn default_mbl() -> f64 {
    DEFAULT_MBL_KN
}
fn default_fraction() -> f64 {
    0.5
}

/// The body of `POST /v1/platforms/{id}/assess`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AssessRequest {
    pub hs: f64,
    pub tz: f64,
    #[serde(default = "default_duration")]
    pub duration_s: f64,
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    #[serde(default = "default_mbl")]
    pub mbl_kn: f64,
    /// The exceedance probability is of `fraction` × MBL.
    #[serde(default = "default_fraction")]
    pub fraction: f64,
    #[serde(default)]
    pub spectrum: SpectrumOptions,
    /// Also simulate the seeds and report the simulator's statistics and the difference.
    #[serde(default)]
    pub compare_simulator: bool,
}

/// What the job stores: the request and the platform's models at submission.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct AssessJob {
    pub platform_id: String,
    pub request: AssessRequest,
    pub varying_ic: bool,
    pub nt: usize,
    /// Checkpoint directories (relative to the data directory) per response.
    pub checkpoints: Vec<(Response, Vec<String>)>,
}

impl AssessRequest {
    /// Checks the request against a platform of record length `nt` and step `dt_s`; returns the sea state.
    pub fn check(&self, nt: usize, dt_s: f64) -> Result<SeaState, String> {
        let sea =
            SeaState::from_hs_tz(self.hs, self.tz, &self.spectrum).map_err(|e| e.to_string())?;
        let sim_dt = crate::sea::SimConfig::default().output_dt_s;
        if (dt_s - sim_dt).abs() > 1e-9 {
            return Err(format!(
                "the simulator synthesises waves every {sim_dt} s but the platform's models take dt {dt_s} s"
            ));
        }
        let min = nt as f64 * dt_s;
        if !(self.duration_s >= min && self.duration_s <= long_sea::MAX_DURATION_S) {
            return Err(format!(
                "duration_s must be between one window ({min} s) and {} s, got {}",
                long_sea::MAX_DURATION_S,
                self.duration_s
            ));
        }
        if self.seeds.is_empty() || self.seeds.len() > MAX_SEEDS {
            return Err(format!(
                "seeds must list 1 to {MAX_SEEDS} seeds, got {}",
                self.seeds.len()
            ));
        }
        if !(self.mbl_kn.is_finite() && self.mbl_kn > 0.0) {
            return Err(format!("mbl_kn must be positive, got {}", self.mbl_kn));
        }
        if !(self.fraction.is_finite() && self.fraction > 0.0 && self.fraction <= 2.0) {
            return Err(format!(
                "fraction (of MBL) must be in (0, 2], got {}",
                self.fraction
            ));
        }
        Ok(sea)
    }

    pub fn threshold_kn(&self) -> f64 {
        self.fraction * self.mbl_kn
    }
}

/// A loaded model answering for one response: a single-response model, or one output channel of a
/// multi-response model (shared by the members of its responses, loaded once).
pub struct Member {
    model: Rc<TrainedModel>,
    output: usize,
}

impl Member {
    /// `model` answering for `response`; an error when it does not predict it.
    pub fn new(model: Rc<TrainedModel>, response: Response) -> Result<Self, String> {
        let output = model
            .responses()
            .iter()
            .position(|r| *r == response)
            .ok_or_else(|| format!("the model does not predict {}", response.name()))?;
        Ok(Self { model, output })
    }

    /// `[n, nt]` row-major: this member's response for `n` records of eta (`[n, nt]`).
    fn predict(&self, eta: &[f32], n: usize, ic: Option<&[f32]>) -> Result<Vec<f32>, String> {
        self.block(&self.raw(eta, n, ic)?, n)
    }

    /// The model's whole prediction, every output.
    fn raw(&self, eta: &[f32], n: usize, ic: Option<&[f32]>) -> Result<Vec<f32>, String> {
        operators::predict(&self.model, eta, n, ic).map_err(|e| e.to_string())
    }

    /// This member's output of a whole prediction (`raw`).
    fn block(&self, values: &[f32], n: usize) -> Result<Vec<f32>, String> {
        let nt = self.model.spec().io().nt;
        let outputs = self.model.responses().len();
        super::platform::output_block(values, n, outputs, nt, self.output)
            .map_err(|e| e.to_string())
    }

    /// The training mean and standard deviation of this member's response (physical units).
    fn training_stats(&self) -> Option<(f64, f64)> {
        let stats = &self.model.meta.normalizer.response;
        Some((*stats.mean.get(self.output)?, *stats.std.get(self.output)?))
    }

    /// Identifies the loaded model (members of one multi-response model share it).
    fn model_key(&self) -> usize {
        Rc::as_ptr(&self.model) as usize
    }
}

/// Loaded checkpoints by directory: a multi-response model standing for several responses is read
/// and prepared once.
type Loaded = std::collections::HashMap<String, Rc<TrainedModel>>;

/// Predicts one response over `eta` records (`[n, len]`) window by window. `motions` supplies, for a
/// varying-IC model, the initial state of a window starting at sample `s` of record `i`.
pub fn predict_long(
    models: &[Member],
    eta: &[Vec<f32>],
    nt: usize,
    ic_at: Option<&dyn Fn(usize, usize) -> [f32; 6]>,
) -> Result<Vec<Vec<f32>>, String> {
    let len = eta[0].len();
    let stride = nt / 2;
    let n = eta.len();
    let mut ends = vec![nt];
    while *ends.last().unwrap_or(&len) < len {
        ends.push((ends.last().copied().unwrap_or(nt) + stride).min(len));
    }
    let mut out = vec![vec![0.0f32; len]; n];
    for (w, &end) in ends.iter().enumerate() {
        let start = end - nt;
        let batch: Vec<f32> = eta
            .iter()
            .flat_map(|r| r[start..end].iter().copied())
            .collect();
        let ic: Option<Vec<f32>> = ic_at.map(|f| (0..n).flat_map(|i| f(i, start)).collect());
        let mut mean = vec![0.0f32; n * nt];
        for m in models {
            let p = m.predict(&batch, n, ic.as_deref())?;
            for (a, b) in mean.iter_mut().zip(&p) {
                *a += b / models.len() as f32;
            }
        }
        let keep_from = if w == 0 { 0 } else { nt - (end - ends[w - 1]) };
        for i in 0..n {
            out[i][start + keep_from..end].copy_from_slice(&mean[i * nt + keep_from..(i + 1) * nt]);
        }
    }
    Ok(out)
}

fn load(
    ctx: &JobContext,
    loaded: &mut Loaded,
    dirs: &[String],
    response: Response,
) -> Result<Vec<Member>, String> {
    let mut members = Vec::with_capacity(dirs.len());
    for d in dirs {
        let model = match loaded.get(d) {
            Some(m) => m.clone(),
            None => {
                let m = ctx
                    .store
                    .artifacts()
                    .local_dir_blocking(d)
                    .map_err(|e| e.to_string())
                    .and_then(|dir| operators::load_checkpoint(&dir).map_err(|e| e.to_string()))
                    .map(|mut m| {
                        // Only predicted with, window after window: the inference form, built once.
                        m.prepare_for_inference();
                        Rc::new(m)
                    })
                    .map_err(|e| format!("loading the model in {d}: {e}"))?;
                loaded.insert(d.clone(), m.clone());
                m
            }
        };
        members.push(Member::new(model, response).map_err(|e| format!("the model in {d}: {e}"))?);
    }
    Ok(members)
}

pub fn run(ctx: &JobContext) -> JobOutcome {
    match run_inner(ctx) {
        Ok(Some(v)) => JobOutcome::Succeeded(v),
        Ok(None) => JobOutcome::Stopped,
        Err(e) => JobOutcome::Failed(e),
    }
}

fn stopped(ctx: &JobContext) -> bool {
    ctx.stop.load(std::sync::atomic::Ordering::Relaxed)
}

/// `f` of every seed in turn, `progress(i, "{what} i of n")` after the i-th; None once the job is
/// told to stop.
fn each_seed<T>(
    ctx: &JobContext,
    seeds: &[u64],
    progress: &dyn Fn(usize, &str),
    what: &str,
    mut f: impl FnMut(u64) -> Result<T, String>,
) -> Result<Option<Vec<T>>, String> {
    let mut out = Vec::with_capacity(seeds.len());
    for (i, &seed) in seeds.iter().enumerate() {
        if stopped(ctx) {
            return Ok(None);
        }
        out.push(f(seed)?);
        progress(i + 1, &format!("{what} {} of {}", i + 1, seeds.len()));
    }
    Ok(Some(out))
}

fn run_inner(ctx: &JobContext) -> Result<Option<Value>, String> {
    let job: AssessJob = serde_json::from_str(&ctx.job.request)
        .map_err(|e| format!("stored request is not an assessment: {e}"))?;
    let req = &job.request;
    tch::set_num_threads(ctx.threads.max(1) as i32);
    let _no_grad = tch::no_grad_guard();
    let started = std::time::Instant::now();
    let sim = long_sea::simulator_for(req.duration_s).map_err(|e| e.to_string())?;
    let seeds = req.seeds.len();
    let steps = if req.compare_simulator { 3 } else { 2 };
    let report = |step: usize, done: usize, what: &str| {
        let f = (step as f64 + done as f64 / seeds as f64) / steps as f64;
        ctx.progress(f.min(1.0), what, None);
    };
    let waves_of = |seed| {
        let e = long_sea::wave_elevation(&sim, req.hs, req.tz, seed, &req.spectrum);
        Ok(e.map_err(|e| e.to_string())?
            .iter()
            .map(|v| *v as f32)
            .collect())
    };
    let what = "synthesised the waves of seed";
    let Some(eta) = each_seed(ctx, &req.seeds, &|i, w| report(0, i, w), what, waves_of)? else {
        return Ok(None);
    };
    let models_of = |r: Response| {
        job.checkpoints
            .iter()
            .find(|(x, _)| *x == r)
            .map(|(_, d)| d)
    };
    let tension_dirs = models_of(Response::Tension).ok_or("the platform has no tension model")?;
    let mut loaded = Loaded::new();
    let tension_models = load(ctx, &mut loaded, tension_dirs, Response::Tension)?;
    let tension = if job.varying_ic {
        // Motions first, each window from the state predicted for its first sample.
        let mut motion_models = Vec::with_capacity(3);
        for r in [Response::Surge, Response::Heave, Response::Pitch] {
            let dirs = models_of(r).ok_or_else(|| {
                format!(
                    "a varying-IC platform needs a {} model for an assessment",
                    r.name()
                )
            })?;
            motion_models.push(load(ctx, &mut loaded, dirs, r)?);
        }
        predict_varying(
            &motion_models,
            &tension_models,
            &eta,
            job.nt,
            sim.config.output_dt_s,
        )?
    } else {
        predict_long(&tension_models, &eta, job.nt, None)?
    };
    report(1, seeds, "predicted the tension of every seed");
    if stopped(ctx) {
        return Ok(None);
    }
    let as_f64 = |v: &Vec<Vec<f32>>| -> Vec<Vec<f64>> {
        v.iter()
            .map(|r| r.iter().map(|x| *x as f64).collect())
            .collect()
    };
    let predicted = super::extremes::tension_statistics(&as_f64(&tension), req.threshold_kn());
    let mut result = json!({
        "platform_id": job.platform_id,
        "sea_state": {"hs": req.hs, "tz": req.tz},
        "duration_s": req.duration_s,
        "seeds": req.seeds,
        "mbl_kn": req.mbl_kn,
        "fraction": req.fraction,
        "threshold_kn": req.threshold_kn(),
        "window": {"nt": job.nt, "stride": job.nt / 2},
        "statistics": predicted,
    });
    if req.compare_simulator {
        let tension_of = |seed| {
            let rec = long_sea::simulated_record(&sim, req.hs, req.tz, seed, &req.spectrum);
            Ok(rec.map_err(|e| e.to_string())?.tension_kn)
        };
        let progress = |i, w: &str| report(2, i, w);
        let Some(truth) = each_seed(ctx, &req.seeds, &progress, "simulated seed", tension_of)?
        else {
            return Ok(None);
        };
        let simulated = super::extremes::tension_statistics(&truth, req.threshold_kn());
        result["difference"] = difference(&predicted, &simulated);
        result["simulator"] = serde_json::to_value(&simulated).unwrap_or(Value::Null);
    }
    result["seconds"] = json!(started.elapsed().as_secs_f64());
    Ok(Some(result))
}

/// Predicted minus simulated, absolute and relative to the simulated value.
pub fn difference(
    predicted: &super::extremes::TensionStatistics,
    simulated: &super::extremes::TensionStatistics,
) -> Value {
    let d = |p: Option<f64>, s: Option<f64>| match (p, s) {
        (Some(p), Some(s)) => json!({"predicted": p, "simulated": s, "difference": p - s,
                                     "relative": (p - s) / s.abs().max(1e-12)}),
        _ => Value::Null,
    };
    json!({
        "maximum_kn": d(Some(predicted.maximum_kn), Some(simulated.maximum_kn)),
        "most_probable_maximum_kn": d(predicted.most_probable_maximum_kn, simulated.most_probable_maximum_kn),
        "exceedance_probability": d(predicted.exceedance_probability, simulated.exceedance_probability),
        "std_kn": d(Some(predicted.std_kn), Some(simulated.std_kn)),
    })
}

/// How far a chained prediction may stray before the assessment calls it diverged: this many training
/// standard deviations from the training mean. A stable model's responses stay within a few; a rollout
/// that feeds its own errors back as the next window's state grows without bound.
const DIVERGED_STDS: f64 = 50.0;

/// An error naming where `values` (samples from `first` on, at `dt`) of `response` leave the finite
/// range, or stray beyond `DIVERGED_STDS` of the training statistics `stats`.
fn check_rollout(
    response: Response,
    values: &[f32],
    first: usize,
    dt: f64,
    stats: Option<(f64, f64)>,
    record: usize,
) -> Result<(), String> {
    let bad = |v: f32| {
        !v.is_finite()
            || stats.is_some_and(|(mean, std)| (v as f64 - mean).abs() > DIVERGED_STDS * std)
    };
    match values.iter().position(|v| bad(*v)) {
        None => Ok(()),
        Some(k) => Err(format!(
            "the chained prediction diverged: {} of seeds[{}] reached {} {} at t = {:.1} s, beyond {DIVERGED_STDS} \
             training standard deviations (each window starts from the state the model predicted for \
             it, so its errors feed back); a model that predicts longer records stably is needed",
            response.name(),
            record,
            values[k],
            response.unit(),
            (first + k) as f64 * dt
        )),
    }
}

/// Varying-IC prediction: window by window, surge/heave/pitch first (their history sets the next
/// window's state), then tension with the same state. Fails, naming where, once a motion diverges.
fn predict_varying(
    motion_models: &[Vec<Member>],
    tension_models: &[Member],
    eta: &[Vec<f32>],
    nt: usize,
    dt: f64,
) -> Result<Vec<Vec<f32>>, String> {
    let len = eta[0].len();
    let n = eta.len();
    let stride = nt / 2;
    let mut history = vec![vec![vec![0.0f32; len]; n]; 3];
    let mut tension = vec![vec![0.0f32; len]; n];
    let mut end = nt;
    let mut prev_end = 0;
    loop {
        let start = end - nt;
        let batch: Vec<f32> = eta
            .iter()
            .flat_map(|r| r[start..end].iter().copied())
            .collect();
        let ic: Vec<f32> = (0..n)
            .flat_map(|i| {
                let h = &history;
                let at = |d: usize, s: usize| h[d][i][s];
                let mut st = [0.0f32; 6];
                if start > 0 {
                    for d in 0..3 {
                        st[d] = at(d, start);
                        st[d + 3] = (at(d, start + 1) - at(d, start - 1)) / (2.0 * dt as f32);
                    }
                }
                st
            })
            .collect();
        let keep_from = nt - (end - prev_end);
        // Every response of a window sees the same eta and state: a multi-response model runs once.
        let mut raw: std::collections::HashMap<usize, Vec<f32>> = Default::default();
        let mut run = |models: &[Member], out: &mut Vec<Vec<f32>>| -> Result<(), String> {
            let mut mean = vec![0.0f32; n * nt];
            for m in models {
                let values = match raw.entry(m.model_key()) {
                    std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                    std::collections::hash_map::Entry::Vacant(e) => {
                        e.insert(m.raw(&batch, n, Some(&ic))?)
                    }
                };
                let p = m.block(values, n)?;
                for (a, b) in mean.iter_mut().zip(&p) {
                    *a += b / models.len() as f32;
                }
            }
            for i in 0..n {
                out[i][start + keep_from..end]
                    .copy_from_slice(&mean[i * nt + keep_from..(i + 1) * nt]);
            }
            Ok(())
        };
        for (d, models) in motion_models.iter().enumerate() {
            run(models, &mut history[d])?;
            let response = [Response::Surge, Response::Heave, Response::Pitch][d];
            let stats = models.first().and_then(Member::training_stats);
            for (i, record) in history[d].iter().enumerate() {
                let from = start + keep_from;
                check_rollout(response, &record[from..end], from, dt, stats, i)?;
            }
        }
        run(tension_models, &mut tension)?;
        if end >= len {
            break;
        }
        prev_end = end;
        end = (end + stride).min(len);
    }
    Ok(tension)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rollout_that_runs_away_or_turns_non_finite_is_named() {
        let stats = Some((0.0, 0.5));
        let calm = [0.1f32, -0.8, 2.0, -1.5];
        assert!(check_rollout(Response::Heave, &calm, 0, 0.2, stats, 0).is_ok());
        let away = [0.1f32, 3.0, 30.0, 300.0];
        let e = check_rollout(Response::Heave, &away, 100, 0.2, stats, 2).unwrap_err();
        assert!(
            e.contains("heave of seeds[2] reached 30 m at t = 20.4 s"),
            "{e}"
        );
        let nan = [0.1f32, f32::NAN];
        let e = check_rollout(Response::Pitch, &nan, 0, 0.2, None, 0).unwrap_err();
        assert!(e.contains("pitch of seeds[0] reached NaN"), "{e}");
    }
}
