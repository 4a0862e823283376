//! Training jobs: resolve the model (a full spec, or a kind with a preset), train one or more trials on
//! a stored dataset, write each epoch's metrics and progress as they happen, and register a model per
//! successful trial with its checkpoint directory written atomically (temp dir + rename). A job for
//! several `responses` trains one multi-response network (`operators::Training`) and registers
//! one model that answers for all of them, with each response's test metrics.
//!
//! A job requeued after a crash skips the trials whose runs already succeeded and resumes the one that
//! was interrupted from its last saved epoch (`operators::resume`); the epochs it repeats are rewritten in
//! place (the store keys metrics by step), so the history has no gap and no duplicate.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use utoipa::ToSchema;

use super::ingest;
use super::schema;
use super::worker::{JobContext, JobOutcome};
use crate::dataset::{Dataset, Response};
use crate::operators::{
    self, Budget, EpochProgress, LrSchedule, ModelSpec, OperatorError, Precision, TrainOptions,
};
use crate::store::artifacts::{ArtifactError, Artifacts};
use crate::store::models::{ModelRow, NewModel};
use crate::store::runs::{NewRun, RunState};

pub use crate::store::artifacts::MODELS_DIR;
pub const MAX_TRIALS: usize = 10;

fn default_preset() -> String {
    "paper".into()
}
fn one() -> usize {
    1
}

/// The body of `POST /v1/jobs`. Exactly one of `response` and `responses` (`api::openapi` adds that
/// to the schema: no derive states it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TrainRequest {
    pub dataset_id: String,
    /// The response one network is trained for; or give responses
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub response: Option<Response>,
    /// Instead of response: two or more responses for ONE multi-response network (model fno, wno,
    /// sa-wno or gru, or a spec whose outputs equals their count), in the order of its outputs; a
    /// preset is the first response's. The job registers one model per trial that answers for every
    /// response listed, with each response's test metrics (metrics.per_response). 422 before anything
    /// is enqueued for a kind without the multi-response form (the message names the kinds that have
    /// it), response and responses both given, a response named twice, a response the dataset lacks,
    /// or a count that disagrees with spec.outputs. With from_model, the model's own responses in its
    /// output order.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = schema::responses)]
    pub responses: Option<Vec<Response>>,
    /// Model kind, used with `preset` (one of the ten kinds). Not needed when `spec` is given.
    #[serde(default)]
    #[schema(schema_with = schema::model)]
    pub model: Option<String>,
    /// paper, paper-caseN (N = 1..10) or small
    #[serde(default = "default_preset")]
    #[schema(default = "paper")]
    pub preset: String,
    /// A full model spec (JSON with a `kind` tag); overrides `model` and `preset`.
    #[serde(default)]
    #[schema(schema_with = schema::spec)]
    pub spec: Option<ModelSpec>,
    /// Full TrainOptions (budget, batch_size, schedule, weight_decay, grad_clip, patience, seed,
    /// split_fractions, max_seconds: a wall-clock cap after which training finishes as if its budget
    /// were spent); otherwise the preset's, adjusted by the fields below
    #[serde(default)]
    #[schema(value_type = Option<Object>)]
    pub training: Option<TrainOptions>,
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
    /// Arithmetic of the training steps: f32, or bf16 for fno, deeponet, sa-deeponet and pod-deeponet
    /// (`operators::BF16_TRAINING_KINDS`): mixed precision as PyTorch's autocast, the weights, optimiser
    /// and loss in f32 and each step's matrix products in bfloat16, faster on a CPU with AVX-512 BF16
    /// or AMX (README, Benchmarks). Validation, test metrics and the model's predictions are f32. 422
    /// for another kind. Overrides training.precision
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(schema_with = schema::precision)]
    pub precision: Option<Precision>,
    /// Trial k trains with seed `seed + k`
    #[serde(default)]
    #[schema(schema_with = schema::seed)]
    pub seed: u64,
    #[serde(default = "one")]
    #[schema(schema_with = schema::trials)]
    pub trials: usize,
    /// Name of the registered models (default: kind-response-dataset prefix)
    #[serde(default)]
    #[schema(schema_with = schema::name)]
    pub name: Option<String>,
    /// Fine-tuning: the id of a registered model to start from (its weights, data-derived buffers
    /// included). Its spec is trained: `model` and `spec`, if given, must agree with it, and its
    /// response, record length and initial-condition form must be the request's and the dataset's
    /// (422 naming the mismatch; 422 for an id that names no model). The new model's
    /// metrics.from_model and its run's params.from_model name it. The preset of its kind gives the
    /// training options, adjusted by the fields here
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from_model: Option<String>,
    /// With from_model only: keep the starting model's normaliser (the network sees the new records
    /// in the units it learnt) or refit one on this dataset's training split
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(inline, default = "keep")]
    pub normalizer: Option<NormalizerMode>,
}

/// What a fine-tuned model's normaliser is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "kebab-case")]
pub enum NormalizerMode {
    /// The starting model's: the network sees the new records in the units it learnt.
    #[default]
    Keep,
    /// Fitted on the new training split, as a fresh training does.
    Refit,
}

impl NormalizerMode {
    pub fn name(self) -> &'static str {
        match self {
            NormalizerMode::Keep => "keep",
            NormalizerMode::Refit => "refit",
        }
    }
}

/// The model a fine-tuning starts from, loaded (weights and description).
pub struct Parent {
    pub id: String,
    pub model: operators::TrainedModel,
}

/// Loads the checkpoint of `row` as a fine-tuning's starting point.
pub fn load_parent(artifacts: &Artifacts, row: &ModelRow) -> Result<Parent, String> {
    artifacts
        .local_dir_blocking(&row.checkpoint_path)
        .map_err(|e| e.to_string())
        .and_then(|dir| operators::load_checkpoint(&dir).map_err(|e| e.to_string()))
        .map(|model| Parent {
            id: row.id.clone(),
            model,
        })
        .map_err(|e| format!("from_model: cannot load model {}: {e}", row.id))
}

/// Response names joined for messages: "surge, heave".
pub fn names(responses: &[Response]) -> String {
    responses
        .iter()
        .map(|r| r.name())
        .collect::<Vec<_>>()
        .join(", ")
}

fn ic_form(varying: bool) -> &'static str {
    if varying {
        "varying initial conditions"
    } else {
        "zero initial conditions"
    }
}

/// What the dataset tells the resolution: record length and whether its initial conditions vary.
#[derive(Debug, Clone, Copy)]
pub struct DatasetShape {
    pub nt: usize,
    pub varying_ic: bool,
}

/// The model and options a trial trains, with the seed applied.
#[derive(Debug, Clone, Serialize)]
pub struct Resolved {
    pub spec: ModelSpec,
    pub options: TrainOptions,
}

impl TrainRequest {
    /// The responses the network is trained for, in output order: `response` alone, or the two or more
    /// of `responses` (each once).
    pub fn targets(&self) -> Result<Vec<Response>, String> {
        match (self.response, &self.responses) {
            (Some(_), Some(_)) => Err(
                "give response (one network per response) or responses (one multi-response network), not both"
                    .into(),
            ),
            (None, None) => Err(
                "give the response to train for (response), or two or more for one multi-response network (responses)"
                    .into(),
            ),
            (Some(r), None) => Ok(vec![r]),
            (None, Some(list)) => {
                if list.len() < 2 {
                    return Err(format!(
                        "responses must list two or more responses for one multi-response network, got {}; for one, give response",
                        list.len()
                    ));
                }
                for (i, r) in list.iter().enumerate() {
                    if list[..i].contains(r) {
                        return Err(format!("responses names {} twice", r.name()));
                    }
                }
                Ok(list.clone())
            }
        }
    }

    /// Checks the request against the dataset's shape and returns the spec and options of trial 0.
    pub fn resolve(&self, shape: DatasetShape, threads: Option<usize>) -> Result<Resolved, String> {
        self.resolve_with(shape, threads, None)
    }

    /// The spec a fine-tuning trains: the starting model's, checked against the request and the
    /// dataset (kind, response, record length, initial-condition form), each mismatch named.
    fn parent_spec(
        &self,
        shape: DatasetShape,
        parent: &Parent,
        targets: &[Response],
    ) -> Result<ModelSpec, String> {
        let spec = parent.model.spec();
        let id = &parent.id;
        if let Some(m) = &self.model {
            if m != spec.kind() {
                return Err(format!(
                    "from_model: model {id} is a {} model; the request asks for '{m}' (leave model out to fine-tune it)",
                    spec.kind()
                ));
            }
        }
        if let Some(s) = &self.spec {
            if s != spec {
                return Err(format!(
                    "from_model: the request's spec ({}) differs from model {id}'s ({}); fine-tuning keeps the architecture, leave spec out",
                    s.kind(),
                    spec.kind()
                ));
            }
        }
        let predicts = parent.model.responses();
        if predicts != targets {
            let hint = if predicts.len() > 1 {
                " (a multi-response model: give its responses, in its output order)"
            } else {
                ""
            };
            return Err(format!(
                "from_model: model {id} predicts {}, not {}{hint}",
                names(&predicts),
                names(targets)
            ));
        }
        if spec.io().nt != shape.nt {
            return Err(format!(
                "from_model: model {id} takes records of {} points but the dataset's have {}",
                spec.io().nt,
                shape.nt
            ));
        }
        if spec.io().initial_conditions != shape.varying_ic {
            return Err(format!(
                "from_model: model {id} was trained with {} but the dataset has {}",
                ic_form(spec.io().initial_conditions),
                ic_form(shape.varying_ic)
            ));
        }
        if matches!(spec, ModelSpec::Linear(_)) {
            return Err(format!(
                "from_model: model {id} is linear, fitted in closed form; train a new one instead"
            ));
        }
        Ok(spec.clone())
    }

    /// As `resolve`, for a fine-tuning with its starting model loaded (`parent`, required exactly when
    /// `from_model` is set).
    pub fn resolve_with(
        &self,
        shape: DatasetShape,
        threads: Option<usize>,
        parent: Option<&Parent>,
    ) -> Result<Resolved, String> {
        if self.trials == 0 || self.trials > MAX_TRIALS {
            return Err(format!(
                "trials must be between 1 and {MAX_TRIALS}, got {}",
                self.trials
            ));
        }
        if self.normalizer.is_some() && self.from_model.is_none() {
            return Err("normalizer (keep or refit) applies only with from_model".into());
        }
        let targets = self.targets()?;
        let first = targets[0];
        let multi_kind = |kind: &str| -> Result<(), String> {
            if targets.len() > 1 && !operators::MULTI_RESPONSE_KINDS.contains(&kind) {
                return Err(format!(
                    "{kind} trains one network per response; responses ({}) needs a kind with the multi-response form: {}",
                    names(&targets),
                    operators::MULTI_RESPONSE_KINDS.join(", ")
                ));
            }
            Ok(())
        };
        let parent_spec = match (&self.from_model, parent) {
            (None, _) => None,
            (Some(id), Some(p)) if *id == p.id => Some(self.parent_spec(shape, p, &targets)?),
            (Some(id), _) => return Err(format!("from_model: model {id} is not loaded")),
        };
        let (spec, preset_options) = match (parent_spec, &self.spec, &self.model) {
            // fine-tuning: the preset of the starting model's kind gives the training options
            (Some(spec), _, _) => {
                let p = operators::preset(
                    spec.kind(),
                    &self.preset,
                    first,
                    shape.nt,
                    shape.varying_ic,
                )
                .map_err(|e| e.to_string())?;
                (spec, Some(p.options))
            }
            (None, Some(spec), model) => {
                if let Some(m) = model {
                    if m != spec.kind() {
                        return Err(format!(
                            "model '{m}' disagrees with the spec's kind '{}'",
                            spec.kind()
                        ));
                    }
                }
                if spec.io().nt != shape.nt {
                    return Err(format!(
                        "the spec is for records of {} points but the dataset's have {}",
                        spec.io().nt,
                        shape.nt
                    ));
                }
                let outputs = spec.io().outputs;
                if outputs != targets.len() {
                    return Err(if targets.len() == 1 {
                        format!(
                            "spec.outputs is {outputs}: a job for one response trains a network of one output; \
                             list the {outputs} responses in responses for a multi-response network"
                        )
                    } else {
                        format!(
                            "spec.outputs is {outputs} but responses lists {} ({}): they must agree",
                            targets.len(),
                            names(&targets)
                        )
                    });
                }
                multi_kind(spec.kind())?;
                (spec.clone(), None)
            }
            (None, None, Some(kind)) => {
                // A multi-response network takes its first response's preset (as `bench accuracy --multi`).
                let mut p = operators::preset(
                    kind,
                    &self.preset,
                    first,
                    shape.nt,
                    shape.varying_ic,
                )
                .map_err(|e| e.to_string())?;
                multi_kind(kind)?;
                p.spec.io_mut().outputs = targets.len();
                (p.spec, Some(p.options))
            }
            (None, None, None) => {
                return Err(
                    "give a model kind (`model`), a full `spec`, or a model to fine-tune (`from_model`)"
                        .into(),
                )
            }
        };
        let mut options = match (&self.training, preset_options) {
            (Some(t), _) => t.clone(),
            (None, Some(p)) => p,
            (None, None) => TrainOptions::default(),
        };
        match (self.epochs, self.iterations) {
            (Some(_), Some(_)) => return Err("give epochs or iterations, not both".into()),
            (Some(0), _) | (_, Some(0)) => {
                return Err("epochs and iterations must be at least 1".into())
            }
            (Some(e), None) => options.budget = Budget::Epochs(e),
            (None, Some(i)) => options.budget = Budget::Iterations(i),
            (None, None) => {}
        }
        if let Some(b) = self.batch_size {
            if b == 0 {
                return Err("batch_size must be at least 1".into());
            }
            options.batch_size = b;
        }
        if let Some(lr) = self.learning_rate {
            if !(lr.is_finite() && lr > 0.0) {
                return Err(format!("learning_rate must be a positive number, got {lr}"));
            }
            options.schedule = LrSchedule::Constant { lr };
        }
        if self.patience.is_some() {
            options.patience = self.patience;
        }
        if let Some(p) = self.precision {
            options.precision = p;
        }
        operators::check_training_precision(spec.kind(), options.precision)?;
        options.seed = self.seed;
        options.threads = threads;
        if let ModelSpec::Linear(linear) = &spec {
            operators::linear::check_taps(linear).map_err(|e| e.to_string())?;
        }
        Ok(Resolved { spec, options })
    }
}

pub fn checkpoint_rel_path(model_id: &str) -> String {
    format!("{MODELS_DIR}/{model_id}")
}

/// Saves a checkpoint as `models/<id>` so that it either exists complete or not at all.
pub fn save_checkpoint_atomically(
    artifacts: &Artifacts,
    model: &operators::TrainedModel,
    model_id: &str,
) -> Result<PathBuf, ArtifactError> {
    artifacts.publish_dir_blocking(&checkpoint_rel_path(model_id), |dir| {
        operators::save_checkpoint(model, dir)
    })
}

fn record_epoch(
    ctx: &JobContext,
    run_id: &str,
    trial: usize,
    trials: usize,
    total: f64,
    p: &EpochProgress,
) {
    let step = p.epoch as i64;
    // The linear kind's "epochs" are ridge strengths, with no training loss.
    let mut points = vec![("lr", step, p.lr), ("epoch_seconds", step, p.seconds)];
    if p.train_loss.is_finite() {
        points.push(("train_loss", step, p.train_loss));
    }
    if p.val_loss.is_finite() {
        points.push(("val_loss", step, p.val_loss));
    }
    if let Err(e) = ctx.block_on(ctx.store.log_metrics(run_id, &points)) {
        tracing::warn!(run = run_id, "cannot record metrics: {e}");
    }
    metrics::histogram!("seakeep_training_epoch_seconds").record(p.seconds);
    let within = (p.epoch as f64 / total.max(1.0)).min(1.0);
    let fraction = (trial as f64 + within) / trials as f64;
    ctx.progress(
        fraction,
        &format!("trial {} of {trials}, epoch {}", trial + 1, p.epoch),
        Some(&json!({
            "trial": trial, "run_id": run_id, "epoch": p.epoch,
            "train_loss": if p.train_loss.is_finite() { Value::from(p.train_loss) } else { Value::Null },
            "val_loss": if p.val_loss.is_finite() { Value::from(p.val_loss) } else { Value::Null },
            "lr": p.lr, "seconds": p.seconds, "progress": fraction,
        })),
    );
}

fn epochs_planned(options: &TrainOptions, n_train: usize) -> f64 {
    match options.budget {
        Budget::Epochs(e) => e as f64,
        Budget::Iterations(i) => {
            let per_epoch = n_train.div_ceil(options.batch_size.max(1)).max(1);
            (i as f64 / per_epoch as f64).ceil()
        }
    }
}

pub fn run(ctx: &JobContext) -> JobOutcome {
    let request: TrainRequest = match serde_json::from_str(&ctx.job.request) {
        Ok(r) => r,
        Err(e) => {
            return JobOutcome::Failed(format!("stored request is not a training request: {e}"))
        }
    };
    let artifacts = ctx.store.artifacts().clone();
    let row = match ctx.block_on(ctx.store.dataset(&request.dataset_id)) {
        Ok(Some(row)) => row,
        Ok(None) => {
            return JobOutcome::Failed(format!("dataset {} no longer exists", request.dataset_id))
        }
        Err(e) => return JobOutcome::Failed(format!("reading the dataset record failed: {e}")),
    };
    let dataset: Dataset = match ingest::load(&artifacts, &row) {
        Ok(d) => d,
        Err(e) => {
            return JobOutcome::Failed(format!("loading dataset {}: {e}", request.dataset_id))
        }
    };
    let shape = DatasetShape {
        nt: dataset.nt(),
        varying_ic: dataset.ic.iter().any(|v| *v != 0.0),
    };
    let parent = match &request.from_model {
        None => None,
        Some(id) => match ctx.block_on(ctx.store.model(id)) {
            Ok(Some(row)) => match load_parent(&artifacts, &row) {
                Ok(p) => Some(p),
                Err(e) => return JobOutcome::Failed(e),
            },
            Ok(None) => return JobOutcome::Failed(format!("from_model {id} no longer exists")),
            Err(e) => return JobOutcome::Failed(format!("reading model {id} failed: {e}")),
        },
    };
    let resolved = match request.resolve_with(shape, Some(ctx.threads), parent.as_ref()) {
        Ok(r) => r,
        Err(e) => return JobOutcome::Failed(e),
    };
    let targets = match request.targets() {
        Ok(t) => t,
        Err(e) => return JobOutcome::Failed(e),
    };
    let target_names: Vec<&str> = targets.iter().map(|r| r.name()).collect();
    let multi = targets.len() > 1;
    let normalizer = request.normalizer.unwrap_or_default();
    let lineage = parent.as_ref().map(|p| super::trial::Lineage {
        model_id: p.id.clone(),
        normalizer: normalizer.name().to_string(),
    });
    let warm = parent.as_ref().map(|p| operators::WarmStart {
        from: &p.model,
        keep_normalizer: normalizer == NormalizerMode::Keep,
    });
    let dt = dataset.t.get(1).copied().unwrap_or(0.0) - dataset.t.first().copied().unwrap_or(0.0);
    let existing = match ctx.block_on(ctx.store.runs_of_job(&ctx.job.id)) {
        Ok(r) => r,
        Err(e) => return JobOutcome::Failed(format!("reading earlier runs failed: {e}")),
    };
    let mut summaries = Vec::new();
    for trial in 0..request.trials {
        if let Some(done) = existing
            .iter()
            .find(|r| r.trial == trial as i64 && r.state == RunState::Succeeded)
        {
            let models = ctx
                .block_on(ctx.store.models_of_run(&done.id))
                .unwrap_or_default();
            summaries.push(json!({
                "trial": trial, "run_id": done.id, "model_id": models.first().map(|m| m.id.clone()),
                "test": done.test_metrics.as_deref(),
                "train_seconds": done.train_seconds, "resumed": true,
            }));
            continue;
        }
        let mut options = resolved.options.clone();
        options.seed = request.seed + trial as u64;
        let mut params = json!({"spec": resolved.spec, "options": options, "seed": options.seed});
        if let Some(l) = &lineage {
            params["from_model"] = json!(l);
        }
        // A multi-response run is listed under its first response; its params name them all.
        if multi {
            params["responses"] = json!(target_names);
        }
        let new_run = NewRun {
            job_id: &ctx.job.id,
            trial: trial as i64,
            kind: resolved.spec.kind(),
            response: targets[0].name(),
            dataset_id: &request.dataset_id,
            params: &params,
        };
        let run = match ctx.block_on(ctx.store.open_run(&new_run)) {
            Ok(r) => r,
            Err(e) => return JobOutcome::Failed(format!("opening the run failed: {e}")),
        };
        let n_train = dataset
            .split
            .as_ref()
            .map(|s| {
                s.iter()
                    .filter(|c| **c == crate::dataset::SPLIT_TRAIN)
                    .count()
            })
            .unwrap_or_else(|| (dataset.len() as f64 * options.split_fractions.0).round() as usize);
        let total = epochs_planned(&options, n_train);
        // On object storage the state is mirrored so that another node can resume the run.
        let mut mirror = artifacts.resume_mirror(&run.id);
        if let Some(m) = mirror.as_mut() {
            m.restore();
        }
        let mut progress = |p: &EpochProgress| {
            record_epoch(ctx, &run.id, trial, request.trials, total, p);
            if let Some(m) = mirror.as_mut() {
                m.sync();
            }
        };
        let resume = operators::resume::ResumeConfig {
            dir: artifacts.resume_dir(&run.id),
            interval: ctx.resume_interval,
        };
        let plan = operators::Training {
            dataset: &dataset,
            responses: &targets,
            spec: &resolved.spec,
            options: &options,
            start: operators::StartFrom {
                resume: Some(&resume),
                warm: warm.as_ref(),
            },
        };
        let trained = super::trial::train_trial(&plan, &mut progress, &ctx.stop);
        // Keep the saved state only for a run that will be resumed (stopped by shutdown or a lost
        // lease), and for a finished one until its model is registered: a crash in between resumes at
        // the last epoch instead of training the trial again.
        let resumable = match &trained {
            Ok(_) => true,
            Err(OperatorError::Cancelled) => ctx.stop_reason().is_some_and(|r| r.resumes()),
            Err(_) => false,
        };
        if !resumable {
            artifacts.remove_resume_blocking(&run.id);
        }
        let super::trial::Trial {
            outcome,
            report: mut test,
            train_seconds,
        } = match trained {
            Ok(t) => t,
            Err(OperatorError::Cancelled) => {
                // A cancelled run ends here; one stopped by shutdown stays open for the resumed job.
                if ctx.stop_reason() == Some(super::StopReason::Cancelled) {
                    let _ = ctx.block_on(ctx.store.finish_run(
                        &run.id,
                        RunState::Cancelled,
                        None,
                        None,
                    ));
                }
                return JobOutcome::Stopped;
            }
            Err(e) => {
                let msg = format!("trial {trial}: {e}");
                let _ = ctx.block_on(ctx.store.finish_run(
                    &run.id,
                    RunState::Failed,
                    Some(&json!({"error": msg})),
                    None,
                ));
                return JobOutcome::Failed(msg);
            }
        };
        let model_id = uuid::Uuid::now_v7().to_string();
        if let Err(e) = save_checkpoint_atomically(&artifacts, &outcome.model, &model_id) {
            artifacts.remove_resume_blocking(&run.id);
            return JobOutcome::Failed(format!("saving the checkpoint failed: {e}"));
        }
        // lineage: a fine-tuned model names the model it started from (GET /v1/models/{id}.metrics)
        test.from_model = lineage.clone();
        let test = test.to_json();
        let name = request.name.clone().unwrap_or_else(|| {
            format!(
                "{}-{}-{}",
                resolved.spec.kind(),
                target_names.join("-"),
                &request.dataset_id[..8.min(request.dataset_id.len())]
            )
        });
        let rel = checkpoint_rel_path(&model_id);
        let new_model = NewModel {
            id: &model_id,
            name: &name,
            run_id: Some(&run.id),
            kind: resolved.spec.kind(),
            response: targets[0].name(),
            dataset_id: Some(&request.dataset_id),
            varying_ic: resolved.spec.io().initial_conditions,
            nt: dataset.nt() as i64,
            dt,
            metrics: &test,
            checkpoint_path: &rel,
            responses: &target_names,
        };
        if let Err(e) = ctx.block_on(ctx.store.register_trial(&new_model, &test, train_seconds)) {
            let _ = artifacts.remove_blocking(&rel);
            return JobOutcome::Failed(format!("registering the model failed: {e}"));
        }
        artifacts.remove_resume_blocking(&run.id);
        summaries.push(json!({
            "trial": trial, "run_id": run.id, "model_id": model_id, "test": test, "train_seconds": train_seconds,
        }));
    }
    JobOutcome::Succeeded(json!({"trials": summaries, "summary": summarize_trials(&summaries)}))
}

const SUMMARY_METRICS: [&str; 4] = ["test_mse", "test_rel_l2", "test_skill", "test_fluct_rel_l2"];

/// Mean and sample standard deviation over trials of the test metrics and training time (and, for a
/// multi-response job, of each response's metrics under `per_response`).
pub fn summarize_trials(trials: &[Value]) -> Value {
    let stat = |get: &dyn Fn(&Value) -> Option<f64>| {
        super::study::mean_std(&trials.iter().filter_map(get).collect::<Vec<f64>>())
    };
    let mut summary = serde_json::Map::new();
    for k in SUMMARY_METRICS {
        summary.insert(k.into(), stat(&|t| t["test"][k].as_f64()));
    }
    summary.insert(
        "train_seconds".into(),
        stat(&|t| t["train_seconds"].as_f64()),
    );
    if let Some(first) = trials
        .iter()
        .find_map(|t| t["test"]["per_response"].as_object())
    {
        let mut per = serde_json::Map::new();
        for r in first.keys() {
            let mut m = serde_json::Map::new();
            for k in SUMMARY_METRICS {
                m.insert(
                    k.into(),
                    stat(&|t| t["test"]["per_response"][r][k].as_f64()),
                );
            }
            per.insert(r.clone(), Value::Object(m));
        }
        summary.insert("per_response".into(), Value::Object(per));
    }
    Value::Object(summary)
}
