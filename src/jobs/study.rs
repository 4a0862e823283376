//! Studies: "which operator is best for this response and this sea". A study request names a dataset,
//! responses, operator kinds (or "all" ten: the paper's nine and the linear baseline) and trials; it expands into one ordinary training job per
//! (kind, response, trial), and its comparison table is computed from those jobs' runs, so the table's
//! numbers are the runs' own.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use utoipa::ToSchema;

use super::schema;
use super::train::{DatasetShape, TrainRequest, MAX_TRIALS};
use super::trial::Trial;
use crate::dataset::Response;
use crate::operators::{ModelSpec, KINDS};
use crate::store::jobs::JobState;

/// Most jobs one study may enqueue (10 kinds x 4 responses x 3 trials = 120 fits).
pub const MAX_STUDY_JOBS: usize = 200;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum OneOrMany<T> {
    One(T),
    Many(Vec<T>),
}

impl<T: Clone> OneOrMany<T> {
    pub fn to_vec(&self) -> Vec<T> {
        match self {
            OneOrMany::One(t) => vec![t.clone()],
            OneOrMany::Many(v) => v.clone(),
        }
    }
}

fn paper() -> String {
    "paper".into()
}
fn one() -> usize {
    1
}

/// The body of `POST /v1/studies` (and what `seakeep study` builds from its flags).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StudyRequest {
    pub dataset_id: String,
    /// One response or several
    #[schema(schema_with = schema::study_responses)]
    pub responses: OneOrMany<Response>,
    /// Operator kinds, or "all" for the nine of the paper plus `linear`
    #[schema(schema_with = schema::study_kinds)]
    pub kinds: OneOrMany<String>,
    /// Preset for every kind without its own entry in `presets`
    #[serde(default = "paper")]
    #[schema(default = "paper")]
    pub preset: String,
    /// A preset per kind
    #[serde(default)]
    pub presets: BTreeMap<String, String>,
    /// Full specs per kind (each a ModelSpec with a kind tag), overriding presets
    #[serde(default)]
    #[schema(value_type = BTreeMap<String, Object>)]
    pub specs: BTreeMap<String, ModelSpec>,
    #[serde(default = "one")]
    #[schema(schema_with = schema::trials)]
    pub trials: usize,
    /// Trial k of every kind trains with seed `seed + k`
    #[serde(default)]
    #[schema(schema_with = schema::seed)]
    pub seed: u64,
    #[serde(default)]
    #[schema(schema_with = schema::count)]
    pub epochs: Option<usize>,
    #[serde(default)]
    #[schema(schema_with = schema::count)]
    pub iterations: Option<usize>,
    #[serde(default)]
    #[schema(schema_with = schema::count)]
    pub batch_size: Option<usize>,
    #[serde(default)]
    #[schema(exclusive_minimum = 0)]
    pub learning_rate: Option<f64>,
    #[serde(default)]
    #[schema(schema_with = schema::patience)]
    pub patience: Option<usize>,
    #[serde(default)]
    #[schema(schema_with = schema::name)]
    pub name: Option<String>,
}

impl StudyRequest {
    pub fn kinds(&self) -> Result<Vec<String>, String> {
        let kinds = match &self.kinds {
            OneOrMany::One(k) if k == "all" => KINDS.iter().map(|k| k.to_string()).collect(),
            other => other.to_vec(),
        };
        if kinds.is_empty() {
            return Err("kinds must name at least one operator kind (or be \"all\")".into());
        }
        for k in &kinds {
            if !KINDS.contains(&k.as_str()) {
                return Err(format!(
                    "unknown model kind '{k}'; expected \"all\" or some of {KINDS:?}"
                ));
            }
        }
        for k in self.presets.keys().chain(self.specs.keys()) {
            if !kinds.contains(k) {
                return Err(format!(
                    "presets/specs name kind '{k}', which the study does not train"
                ));
            }
        }
        Ok(kinds)
    }

    /// One training request per (response, kind, trial), each checked against the dataset's shape.
    pub fn expand(&self, shape: DatasetShape) -> Result<Vec<TrainRequest>, String> {
        let kinds = self.kinds()?;
        let responses = self.responses.to_vec();
        if responses.is_empty() {
            return Err("responses must name at least one response".into());
        }
        if self.trials == 0 || self.trials > MAX_TRIALS {
            return Err(format!(
                "trials must be between 1 and {MAX_TRIALS}, got {}",
                self.trials
            ));
        }
        let total = kinds.len() * responses.len() * self.trials;
        if total > MAX_STUDY_JOBS {
            return Err(format!(
                "the study would enqueue {total} jobs; at most {MAX_STUDY_JOBS}"
            ));
        }
        let mut out = Vec::with_capacity(total);
        for response in &responses {
            for kind in &kinds {
                for trial in 0..self.trials {
                    let request = TrainRequest {
                        dataset_id: self.dataset_id.clone(),
                        response: Some(*response),
                        responses: None,
                        model: Some(kind.clone()),
                        preset: self
                            .presets
                            .get(kind)
                            .cloned()
                            .unwrap_or_else(|| self.preset.clone()),
                        spec: self.specs.get(kind).cloned(),
                        training: None,
                        epochs: self.epochs,
                        iterations: self.iterations,
                        batch_size: self.batch_size,
                        learning_rate: self.learning_rate,
                        patience: self.patience,
                        precision: None,
                        seed: self.seed + trial as u64,
                        trials: 1,
                        name: self
                            .name
                            .as_ref()
                            .map(|n| format!("{n}-{kind}-{}", response.name())),
                        from_model: None,
                        normalizer: None,
                    };
                    if trial == 0 {
                        request
                            .resolve(shape, None)
                            .map_err(|e| format!("{kind} for {}: {e}", response.name()))?;
                    }
                    out.push(request);
                }
            }
        }
        Ok(out)
    }
}

/// One finished (or not) trial of a study, as read from its job and run.
#[derive(Debug, Clone, Serialize, ToSchema)]
#[schema(as = StudyTrial)]
pub struct TrialResult {
    pub kind: String,
    pub response: String,
    #[schema(schema_with = schema::seed)]
    pub seed: u64,
    pub job_id: String,
    #[schema(inline)]
    pub state: JobState,
    pub run_id: Option<String>,
    pub model_id: Option<String>,
    pub test_mse: Option<f64>,
    pub test_rel_l2: Option<f64>,
    /// 1 - MSE / MSE of the trivial predictor (see `operators::metrics`).
    pub test_skill: Option<f64>,
    /// Relative L2 of the fluctuation about each record's own mean (see `operators::metrics`).
    pub test_fluct_rel_l2: Option<f64>,
    pub train_seconds: Option<f64>,
    pub inference_ms_per_record: Option<f64>,
}

impl TrialResult {
    /// A trial in `state` with no run, model or metrics (yet).
    pub fn unmeasured(
        kind: &str,
        response: Response,
        seed: u64,
        job_id: String,
        state: JobState,
    ) -> Self {
        TrialResult {
            kind: kind.to_string(),
            response: response.name().to_string(),
            seed,
            job_id,
            state,
            run_id: None,
            model_id: None,
            test_mse: None,
            test_rel_l2: None,
            test_skill: None,
            test_fluct_rel_l2: None,
            train_seconds: None,
            inference_ms_per_record: None,
        }
    }

    /// This trial, succeeded with the test metrics of `trial` (a training run in this process).
    pub fn measured(self, trial: &Trial) -> Self {
        let m = &trial.report.metrics;
        TrialResult {
            state: JobState::Succeeded,
            test_mse: Some(m.test_mse),
            test_rel_l2: Some(m.test_rel_l2),
            test_skill: m.test_skill,
            test_fluct_rel_l2: Some(m.test_fluct_rel_l2),
            train_seconds: Some(trial.train_seconds),
            inference_ms_per_record: trial.report.inference_ms_per_record,
            ..self
        }
    }
}

/// Mean and sample standard deviation of `xs` as `{mean, std, n}` (null when empty).
pub fn mean_std(xs: &[f64]) -> Value {
    match mean_sample_std(xs) {
        None => Value::Null,
        Some((mean, std)) => json!({"mean": mean, "std": std, "n": xs.len()}),
    }
}

/// Mean and sample standard deviation (0 for a single value); `None` for no values.
pub fn mean_sample_std(xs: &[f64]) -> Option<(f64, f64)> {
    if xs.is_empty() {
        return None;
    }
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let std = if xs.len() > 1 {
        (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    Some((mean, std))
}

/// The metric the paper ranks a response by: MSE for the motions, relative L2 for the tension.
pub fn ranking_metric(response: &str) -> &'static str {
    if response == "tension" {
        "test_rel_l2"
    } else {
        "test_mse"
    }
}

/// The comparison: per (kind, response) mean and sample standard deviation over succeeded trials, the
/// trials themselves, and the best kind per response by the paper's metric.
pub fn comparison(trials: &[TrialResult]) -> Value {
    let mut groups: BTreeMap<(String, String), Vec<&TrialResult>> = BTreeMap::new();
    for t in trials {
        groups
            .entry((t.response.clone(), t.kind.clone()))
            .or_default()
            .push(t);
    }
    let mut rows = Vec::new();
    let mut best: BTreeMap<String, (f64, String)> = BTreeMap::new();
    for ((response, kind), ts) in &groups {
        let ok: Vec<&&TrialResult> = ts
            .iter()
            .filter(|t| t.state == JobState::Succeeded)
            .collect();
        let col = |f: &dyn Fn(&TrialResult) -> Option<f64>| -> Vec<f64> {
            ok.iter().filter_map(|t| f(t)).collect()
        };
        let mse = col(&|t| t.test_mse);
        let rel = col(&|t| t.test_rel_l2);
        let rank_values = if ranking_metric(response) == "test_mse" {
            &mse
        } else {
            &rel
        };
        if !rank_values.is_empty() && ok.len() == ts.len() {
            let mean = rank_values.iter().sum::<f64>() / rank_values.len() as f64;
            let entry = best
                .entry(response.clone())
                .or_insert((f64::INFINITY, String::new()));
            if mean < entry.0 {
                *entry = (mean, kind.clone());
            }
        }
        rows.push(json!({
            "kind": kind,
            "response": response,
            "trials": ts.len(),
            "succeeded": ok.len(),
            "test_mse": mean_std(&mse),
            "test_rel_l2": mean_std(&rel),
            "test_skill": mean_std(&col(&|t| t.test_skill)),
            "test_fluct_rel_l2": mean_std(&col(&|t| t.test_fluct_rel_l2)),
            "train_seconds": mean_std(&col(&|t| t.train_seconds)),
            "inference_ms_per_record": mean_std(&col(&|t| t.inference_ms_per_record)),
            "model_ids": ok.iter().filter_map(|t| t.model_id.clone()).collect::<Vec<_>>(),
        }));
    }
    let best: BTreeMap<String, Value> = best
        .into_iter()
        .map(|(r, (v, k))| {
            let metric = ranking_metric(&r);
            (r, json!({"kind": k, "metric": metric, "mean": v}))
        })
        .collect();
    json!({"rows": rows, "best": best})
}

/// A plain-text table of `comparison`'s rows for the CLI.
pub fn format_table(comparison: &Value) -> String {
    let mut out = format!(
        "{:<10} {:<17} {:>7} {:>24} {:>24} {:>8} {:>9} {:>10}\n",
        "response",
        "kind",
        "trials",
        "test MSE (mean ± std)",
        "rel L2 (mean ± std)",
        "skill",
        "fluct L2",
        "train s"
    );
    let mean = |v: &Value| {
        v["mean"]
            .as_f64()
            .map(|m| format!("{m:.3}"))
            .unwrap_or_else(|| "-".into())
    };
    let cell = |v: &Value| match (v["mean"].as_f64(), v["std"].as_f64()) {
        (Some(m), Some(s)) => format!("{m:.3e} ± {s:.1e}"),
        _ => "-".into(),
    };
    for r in comparison["rows"].as_array().into_iter().flatten() {
        out.push_str(&format!(
            "{:<10} {:<17} {:>7} {:>24} {:>24} {:>8} {:>9} {:>10}\n",
            r["response"].as_str().unwrap_or(""),
            r["kind"].as_str().unwrap_or(""),
            format!("{}/{}", r["succeeded"], r["trials"]),
            cell(&r["test_mse"]),
            cell(&r["test_rel_l2"]),
            mean(&r["test_skill"]),
            mean(&r["test_fluct_rel_l2"]),
            r["train_seconds"]["mean"]
                .as_f64()
                .map(|s| format!("{s:.1}"))
                .unwrap_or_else(|| "-".into()),
        ));
    }
    for (response, b) in comparison["best"].as_object().into_iter().flatten() {
        out.push_str(&format!(
            "best for {response}: {} ({} {:.3e})\n",
            b["kind"].as_str().unwrap_or(""),
            b["metric"].as_str().unwrap_or(""),
            b["mean"].as_f64().unwrap_or(f64::NAN)
        ));
    }
    out
}
