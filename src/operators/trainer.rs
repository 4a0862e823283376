//! Training loop shared by every kind: seeded split and normalisation from the training split, Adam with a
//! learning-rate schedule, mini-batches, per-epoch validation keeping the best weights, early stopping,
//! gradient clipping, the self-adaptive point weights of the `sa-*` kinds, progress and cancellation.
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use tch::nn::{self, OptimizerConfig};
use tch::{Kind, Tensor};

use super::checkpoint::TrainedModel;
use super::metrics::{evaluate, Metrics};
use super::normalizer::Normalizer;
use super::resume::ResumeConfig;
use super::spec::ModelSpec;
use super::split::{check_dataset, dataset_fingerprint, split_indices};
use super::Precision;
use super::{Inputs, OperatorError, Result};
use crate::dataset::{Dataset, Response};

static SEED_LOCK: Mutex<()> = Mutex::new(());

/// Learning rate as a function of progress.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum LrSchedule {
    Constant {
        lr: f64,
    },
    /// `lr * gamma^(epoch / every_epochs)` (PyTorch's StepLR, as in the FNO and WNO codes).
    StepDecay {
        lr: f64,
        every_epochs: usize,
        gamma: f64,
    },
    /// `lr` until the first boundary iteration, then each boundary's rate (the paper's "vary lr").
    Piecewise {
        lr: f64,
        boundaries: Vec<(usize, f64)>,
    },
}

impl LrSchedule {
    /// The paper's "vary lr", as in its W-DeepONet code: 5e-4 for the first 80,000 iterations, then 1e-5.
    pub fn paper_vary_lr() -> LrSchedule {
        LrSchedule::Piecewise {
            lr: 5e-4,
            boundaries: vec![(80_000, 1e-5)],
        }
    }

    pub fn at(&self, epoch: usize, iteration: usize) -> f64 {
        match self {
            LrSchedule::Constant { lr } => *lr,
            LrSchedule::StepDecay {
                lr,
                every_epochs,
                gamma,
            } => lr * gamma.powi((epoch / (*every_epochs).max(1)) as i32),
            LrSchedule::Piecewise { lr, boundaries } => boundaries
                .iter()
                .filter(|(b, _)| iteration >= *b)
                .map(|(_, r)| *r)
                .next_back()
                .unwrap_or(*lr),
        }
    }
}

/// The training objective (the test metrics are the paper's either way).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Loss {
    /// Mean squared error over records and points (normalised units).
    #[default]
    Mse,
    /// Mean over records of ||y_hat - y|| / ||y|| in normalised units (the reference FNO and WNO codes'
    /// LpLoss). Normalised, not physical, units: a physical tension record's norm is its pretension.
    RelL2,
}

/// How long to train.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Budget {
    Epochs(usize),
    /// Optimiser steps (the DeepONet and GRU tables count iterations); validation still runs per epoch.
    Iterations(usize),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainOptions {
    pub budget: Budget,
    pub batch_size: usize,
    pub schedule: LrSchedule,
    /// Adam's (L2-coupled) weight decay.
    #[serde(default)]
    pub weight_decay: f64,
    /// Clip the global gradient L2 norm to this value.
    #[serde(default)]
    pub grad_clip: Option<f64>,
    /// Stop after this many epochs without a better validation loss.
    #[serde(default)]
    pub patience: Option<usize>,
    pub seed: u64,
    /// libtorch intra-op threads (None: leave libtorch's setting).
    #[serde(default)]
    pub threads: Option<usize>,
    /// Train / validation fractions of the seeded split made when the dataset has no `split`.
    #[serde(default = "default_fractions")]
    pub split_fractions: (f64, f64),
    /// Wall-clock cap (s) of this call, on top of `budget`: training stops after the first optimiser
    /// step past it and finishes as if the budget were spent (validation, best weights, test). For
    /// equal-time comparisons such as the reduced paper study; `None` for no cap.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_seconds: Option<f64>,
    /// As `max_seconds`, in CPU seconds of this process (user + system, all threads): a budget that
    /// another process's load on the machine does not shrink, for benchmarks on shared machines.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_cpu_seconds: Option<f64>,
    /// Training objective (default MSE; presets choose, see docs/operators.md).
    #[serde(default)]
    pub loss: Loss,
    /// Arithmetic of the training steps: f32 (the default), or bf16 for the kinds in
    /// `BF16_TRAINING_KINDS` (mixed precision: f32 weights, optimiser and loss; bf16 products). Omitted
    /// from the JSON when f32, so runs recorded before it read and compare as before.
    #[serde(default, skip_serializing_if = "is_f32")]
    pub precision: Precision,
}

fn is_f32(p: &Precision) -> bool {
    *p == Precision::F32
}

fn default_fractions() -> (f64, f64) {
    (0.8, 0.1)
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            budget: Budget::Epochs(100),
            batch_size: 20,
            schedule: LrSchedule::Constant { lr: 1e-3 },
            weight_decay: 0.0,
            grad_clip: None,
            patience: None,
            seed: 0,
            threads: None,
            split_fractions: default_fractions(),
            max_seconds: None,
            max_cpu_seconds: None,
            loss: Loss::Mse,
            precision: Precision::F32,
        }
    }
}

/// Reported after every epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochProgress {
    pub epoch: usize,
    pub iteration: usize,
    /// Mean training loss over the epoch's batches (normalised units, point-weighted for `sa-*`).
    pub train_loss: f64,
    /// Mean squared error on the validation split (normalised units, unweighted); NaN when it is empty.
    pub val_loss: f64,
    pub lr: f64,
    pub seconds: f64,
    pub best_epoch: usize,
    /// CPU seconds of this process since training started (user + system, all threads).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_seconds: Option<f64>,
    /// Mean relative L2 error per validation record, physical units, one entry per response (the
    /// paper's test metric on the validation split); empty when there is no validation split.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub val_rel_l2: Vec<f64>,
    /// As `val_rel_l2`, of each record's fluctuation about its own mean (the tension metric).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub val_fluct_rel_l2: Vec<f64>,
}

/// CPU seconds (user + system, all threads) this process has used, from /proc/self/stat; `None`
/// where it cannot be read (not Linux).
pub fn process_cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name (which may hold spaces): state is field 3, utime
    // and stime fields 14 and 15, in clock ticks (proc(5)). USER_HZ is 100 on every Linux ABI that
    // exposes it to user space (sysconf(_SC_CLK_TCK)).
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| fields.get(i - 3)?.parse::<f64>().ok();
    Some((ticks(14)? + ticks(15)?) / 100.0)
}

/// Set to true from any thread to stop training between batches.
pub type CancelFlag = AtomicBool;

/// Initial self-adaptive parameter: weight sin^2(2 pi 1.05) = 0.095, near the authors' start (lam = 1,
/// weight 0) but off the stationary point, so the ascent can move it.
const SA_LAM0: f64 = 1.05;

fn sa_weight(lam: &Tensor) -> Tensor {
    (lam * (2.0 * std::f64::consts::PI)).sin().square()
}

#[derive(Debug)]
pub struct TrainOutcome {
    /// The best-validation weights.
    pub model: TrainedModel,
    /// Test split, physical units.
    pub test: Metrics,
    /// The trivial predictor (the training split's mean response at each time point) on the same test split.
    pub trivial_test: Metrics,
    pub best_epoch: usize,
    pub epochs: usize,
    pub iterations: usize,
    pub train_seconds: f64,
    pub history: Vec<EpochProgress>,
    pub split_sizes: (usize, usize, usize),
    /// Final self-adaptive loss weights sin^2(2 pi lam) per point, in [0, 1] (`sa-*` kinds only).
    pub point_weights: Option<Vec<f64>>,
    /// Test and trivial-predictor metrics of each response, in the model's output order (one entry,
    /// equal to `test` and `trivial_test`, for a single-response model).
    pub per_response: Vec<ResponseMetrics>,
    /// CPU seconds of this process the training took (user + system, all threads), where readable.
    pub cpu_seconds: Option<f64>,
}

/// One response's test metrics in a (multi-response) training outcome.
#[derive(Debug, Clone)]
pub struct ResponseMetrics {
    pub response: Response,
    pub test: Metrics,
    pub trivial_test: Metrics,
}

impl ResponseMetrics {
    pub fn skill(&self) -> f64 {
        super::metrics::skill(self.test.mse, self.trivial_test.mse)
    }
}

impl TrainOutcome {
    /// 1 - test MSE / trivial test MSE (see `metrics`).
    pub fn skill(&self) -> f64 {
        super::metrics::skill(self.test.mse, self.trivial_test.mse)
    }
}

struct Split {
    eta: Tensor,
    y: Tensor,
    ic: Tensor,
}

impl Split {
    fn len(&self) -> i64 {
        self.eta.size()[0]
    }
}

/// Trains `spec` for `response` on `dataset` from a fresh initialisation: `Training::run` for one
/// response. `progress` is called after every epoch; setting `cancel` stops between batches with
/// `OperatorError::Cancelled`.
pub fn train(
    dataset: &Dataset,
    response: Response,
    spec: &ModelSpec,
    options: &TrainOptions,
    progress: &mut dyn FnMut(&EpochProgress),
    cancel: &CancelFlag,
) -> Result<TrainOutcome> {
    Training::new(dataset, &[response], spec, options).run(progress, cancel)
}

/// Fine-tuning: the trained model a training starts from instead of a fresh initialisation. Its spec
/// must be the one trained (same kind, sizes, nt, initial-condition form) and its responses the same.
pub struct WarmStart<'a> {
    pub from: &'a TrainedModel,
    /// Keep `from`'s normaliser (the network sees the new data in the units it learnt) or refit it
    /// on the new training split.
    pub keep_normalizer: bool,
}

/// What a training starts from besides its data and spec. The default is a fresh training.
#[derive(Clone, Copy, Default)]
pub struct StartFrom<'a> {
    /// Its own state saved in a directory: saved at epoch boundaries (at most every
    /// `resume.interval`), and continued when the directory holds the state of this same training.
    pub resume: Option<&'a ResumeConfig>,
    /// A trained model's weights (data-derived buffers included) instead of a fresh initialisation.
    pub warm: Option<&'a WarmStart<'a>>,
}

/// One training: a network of `spec` for `responses` on `dataset` with `options`, started as `start`
/// says. Several responses make the multi-response form (`spec.io().outputs` equal to their count,
/// each response normalised by its own statistics; the outcome's `test` is the first response's,
/// `per_response` has them all). `run` is the one path every entry point takes: the HTTP jobs,
/// `seakeep train` and `study`, the benches and `train`.
#[derive(Clone, Copy)]
pub struct Training<'a> {
    pub dataset: &'a Dataset,
    pub responses: &'a [Response],
    pub spec: &'a ModelSpec,
    pub options: &'a TrainOptions,
    pub start: StartFrom<'a>,
}

impl<'a> Training<'a> {
    /// A fresh training (`start` is the default).
    pub fn new(
        dataset: &'a Dataset,
        responses: &'a [Response],
        spec: &'a ModelSpec,
        options: &'a TrainOptions,
    ) -> Self {
        Training {
            dataset,
            responses,
            spec,
            options,
            start: StartFrom::default(),
        }
    }

    /// Saving its state in `resume.dir` and continuing from it (`StartFrom::resume`).
    pub fn resuming(mut self, resume: &'a ResumeConfig) -> Self {
        self.start.resume = Some(resume);
        self
    }

    /// Trains. `progress` is called after every epoch run in this call; setting `cancel` stops
    /// between batches with `OperatorError::Cancelled`.
    pub fn run(
        &self,
        progress: &mut dyn FnMut(&EpochProgress),
        cancel: &CancelFlag,
    ) -> Result<TrainOutcome> {
        let Training {
            dataset,
            responses,
            spec,
            options,
            start: StartFrom { resume, warm },
        } = *self;
        check_request(dataset, responses, spec, options, warm)?;
        if let Some(t) = options.threads {
            tch::set_num_threads(t.max(1) as i32);
        }
        let clock = Clock::start(options);
        let data = Prepared::new(dataset, responses, options, warm)?;
        let with_ic = spec.io().initial_conditions;

        // libtorch's generator is process-global: hold a lock from seeding to the end of initialisation
        // so concurrent trainings (a worker pool, parallel tests) cannot interleave draws and break
        // determinism.
        let init_guard = SEED_LOCK
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        tch::manual_seed(options.seed as i64);
        let fingerprint = dataset_fingerprint(dataset);
        let mut model = init_model(dataset, responses, spec, &data, &fingerprint, warm)?;
        model.net_mut().set_training_precision(options.precision)?;
        let k = model.net().prefix_len() as i64;
        if let ModelSpec::Linear(linear) = spec {
            drop(init_guard);
            return fit_linear(model, linear, &data, with_ic, &clock, progress, cancel);
        }
        let lr0 = options.schedule.at(0, 0);
        let mut opt = nn::Adam {
            wd: options.weight_decay,
            ..Default::default()
        }
        .build(model.var_store(), lr0)?;
        let mut sa = spec
            .self_adaptive()
            .map(|s| SelfAdaptive::new(&model, &data.train, with_ic, s.lr))
            .transpose()?;
        drop(init_guard);

        let mut run = Progress::fresh(&model, data.train.len() as usize, options.seed);
        if let Some(saved) = resume
            .map(|r| super::resume::load(&r.dir, spec, options, &fingerprint))
            .transpose()?
            .flatten()
        {
            run.restore(saved, &mut model, sa.as_mut())?;
        }
        let mut saver = resume.map(|config| Saver {
            config,
            last: Instant::now(),
        });
        let batch = BatchStep {
            options,
            with_ic,
            k,
            clock: &clock,
            cancel,
        };
        // At least one step always runs, so a spent cap still yields a (barely) trained model.
        let mut stepped = false;
        while !(run.done(options.budget) || stepped && clock.out_of_time()) {
            let (train_loss, lr) = batch.epoch(
                &model,
                &mut opt,
                sa.as_mut(),
                &data.train,
                &mut run,
                &mut stepped,
            )?;
            run.epoch += 1;
            let (val_loss, val_rel_l2, val_fluct_rel_l2) = if data.val.len() > 0 {
                eval_loss(&model, &data.val, with_ic, k)
            } else {
                (f64::NAN, vec![], vec![])
            };
            if !train_loss.is_finite() {
                return Err(OperatorError::Diverged(train_loss, run.epoch));
            }
            // the best epoch by validation loss; by training loss when there is no validation split
            let score = if val_loss.is_finite() {
                val_loss
            } else {
                train_loss
            };
            run.best.offer(score, run.epoch, &model);
            let p = EpochProgress {
                epoch: run.epoch,
                iteration: run.iteration,
                train_loss,
                val_loss,
                lr,
                seconds: clock.seconds(),
                best_epoch: run.best.epoch,
                cpu_seconds: clock.cpu_used(),
                val_rel_l2,
                val_fluct_rel_l2,
            };
            progress(&p);
            run.history.push(p);
            let stopping = options
                .patience
                .is_some_and(|patience| run.epoch - run.best.epoch >= patience);
            if let Some(s) = saver.as_mut() {
                if !stopping && !run.done(options.budget) {
                    s.maybe_save(spec, options, &fingerprint, &run, &model, sa.as_ref())?;
                }
            }
            if stopping {
                break;
            }
        }
        model.restore(&run.best.weights)?;
        let train_seconds = clock.seconds();
        let per_response = test_metrics(&model, &data.raw_train, &data.raw_test, with_ic, k)?;
        let point_weights = sa.as_ref().map(SelfAdaptive::weights).transpose()?;
        Ok(TrainOutcome {
            point_weights,
            model,
            test: per_response[0].test.clone(),
            trivial_test: per_response[0].trivial_test.clone(),
            per_response,
            cpu_seconds: clock.cpu_used(),
            best_epoch: run.best.epoch,
            epochs: run.epoch,
            iterations: run.iteration,
            train_seconds,
            history: run.history,
            split_sizes: data.sizes,
        })
    }
}

/// Refuses, before any work, a request the trainer cannot honour: responses that disagree with the
/// spec's outputs or are named twice, caps that are not seconds, a zero batch, a warm start from another
/// spec, data the spec cannot read.
fn check_request(
    dataset: &Dataset,
    responses: &[Response],
    spec: &ModelSpec,
    options: &TrainOptions,
    warm: Option<&WarmStart>,
) -> Result<()> {
    let Some(&response) = responses.first() else {
        return Err(OperatorError::InvalidOptions(
            "name at least one response to train on".into(),
        ));
    };
    if responses.len() != spec.io().outputs {
        return Err(OperatorError::InvalidSpec(format!(
            "the {} spec predicts {} response(s) (outputs) but {} were named: {:?}",
            spec.kind(),
            spec.io().outputs,
            responses.len(),
            responses.iter().map(|r| r.name()).collect::<Vec<_>>()
        )));
    }
    for (i, r) in responses.iter().enumerate() {
        if responses[..i].contains(r) {
            return Err(OperatorError::InvalidOptions(format!(
                "response {} is named twice",
                r.name()
            )));
        }
    }
    for (what, cap) in [
        ("max_seconds", options.max_seconds),
        ("max_cpu_seconds", options.max_cpu_seconds),
    ] {
        // 0 is a spent cap: one optimiser step runs, then training finishes.
        if cap.is_some_and(|c| !(c.is_finite() && c >= 0.0)) {
            return Err(OperatorError::InvalidOptions(format!(
                "{what} must be a non-negative number of seconds, got {}",
                cap.unwrap_or_default()
            )));
        }
    }
    if options.batch_size == 0 {
        return Err(OperatorError::InvalidOptions(
            "batch_size must be at least 1".into(),
        ));
    }
    super::check_training_precision(spec.kind(), options.precision)
        .map_err(OperatorError::InvalidOptions)?;
    if let Some(w) = warm {
        if w.from.spec() != spec || w.from.responses() != responses {
            return Err(OperatorError::InvalidOptions(format!(
                "fine-tuning needs the starting model's own spec and response ({} for {}); got {} for {}",
                w.from.spec().kind(),
                w.from.meta.response.name(),
                spec.kind(),
                response.name()
            )));
        }
        if matches!(spec, ModelSpec::Linear(_)) {
            return Err(OperatorError::InvalidOptions(
                "a linear model is fitted in closed form: it cannot start from another's weights"
                    .into(),
            ));
        }
    }
    for &r in responses {
        check_dataset(dataset, r, spec)?;
    }
    Ok(())
}

/// The clock a training's caps are counted on: wall time since the start, and the process's CPU time.
struct Clock {
    started: Instant,
    cpu0: Option<f64>,
    max_seconds: Option<f64>,
    max_cpu_seconds: Option<f64>,
}

impl Clock {
    fn start(options: &TrainOptions) -> Clock {
        Clock {
            started: Instant::now(),
            cpu0: process_cpu_seconds(),
            max_seconds: options.max_seconds,
            max_cpu_seconds: options.max_cpu_seconds,
        }
    }

    fn seconds(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn cpu_used(&self) -> Option<f64> {
        Some(process_cpu_seconds()? - self.cpu0?)
    }

    /// A cap is spent (an unreadable CPU clock counts as spent, so a CPU cap never runs unbounded).
    fn out_of_time(&self) -> bool {
        self.max_seconds.is_some_and(|s| self.seconds() >= s)
            || self
                .max_cpu_seconds
                .is_some_and(|s| self.cpu_used().is_none_or(|used| used >= s))
    }
}

/// The seeded split, in physical units (for the test metrics) and normalised (what the network sees),
/// with the normaliser fitted on the training split (or a warm start's, kept).
struct Prepared {
    raw_train: Split,
    raw_test: Split,
    train: Split,
    val: Split,
    norm: Normalizer,
    sizes: (usize, usize, usize),
}

impl Prepared {
    fn new(
        dataset: &Dataset,
        responses: &[Response],
        options: &TrainOptions,
        warm: Option<&WarmStart>,
    ) -> Result<Prepared> {
        let (n, nt) = (dataset.len() as i64, dataset.nt() as i64);
        let eta_all = Tensor::from_slice(&dataset.eta).view([n, nt]);
        let blocks: Vec<Tensor> = responses
            .iter()
            .map(|r| Tensor::from_slice(&dataset.responses[r]).view([n, nt]))
            .collect();
        let y_all = Tensor::cat(&blocks, 1);
        let ic_all = Tensor::from_slice(&dataset.ic).view([n, 6]);
        let idx = split_indices(dataset, options.split_fractions, options.seed)?;
        let take = |i: &Vec<i64>| {
            let i = Tensor::from_slice(i);
            Split {
                eta: eta_all.index_select(0, &i),
                y: y_all.index_select(0, &i),
                ic: ic_all.index_select(0, &i),
            }
        };
        let (raw_train, raw_val, raw_test) = (take(&idx[0]), take(&idx[1]), take(&idx[2]));
        let norm = match warm {
            Some(w) if w.keep_normalizer => w.from.meta.normalizer.clone(),
            _ => Normalizer::fit_stacked(
                &raw_train.eta,
                &raw_train.y,
                responses.len(),
                &raw_train.ic,
            ),
        };
        let encode = |s: &Split| Split {
            eta: norm.eta.encode(&s.eta.unsqueeze(2)).squeeze_dim(2),
            y: norm.encode_response(&s.y),
            ic: norm.ic.encode(&s.ic),
        };
        let (train, val) = (encode(&raw_train), encode(&raw_val));
        Ok(Prepared {
            raw_train,
            raw_test,
            train,
            val,
            norm,
            sizes: (idx[0].len(), idx[1].len(), idx[2].len()),
        })
    }
}

/// A fresh model of `spec` (under the caller's seed lock) with its metadata and data-derived buffers
/// (POD bases and the like), or a warm start's weights over them.
fn init_model(
    dataset: &Dataset,
    responses: &[Response],
    spec: &ModelSpec,
    data: &Prepared,
    fingerprint: &str,
    warm: Option<&WarmStart>,
) -> Result<TrainedModel> {
    let mut model = TrainedModel::new(
        spec,
        responses[0],
        data.norm.clone(),
        fingerprint.to_string(),
    )?;
    if responses.len() > 1 {
        model.meta.responses = responses.to_vec();
    }
    model.meta.dt_s = if dataset.nt() > 1 {
        dataset.t[1] - dataset.t[0]
    } else {
        1.0
    };
    let k = model.net().prefix_len() as i64;
    model.meta.prefix_mean = Vec::<f64>::try_from(
        data.raw_train
            .y
            .narrow(1, 0, k)
            .to_kind(Kind::Double)
            .mean_dim(0, false, Kind::Double),
    )?;
    model
        .net_mut()
        .fit_training_data(&data.train.eta, &data.train.y)?;
    if let Some(w) = warm {
        model.restore(&w.from.snapshot())?;
    }
    Ok(model)
}

/// The `linear` kind: fitted in closed form, one "epoch" per ridge strength tried (its validation MSE,
/// the learning-rate field holding the relative ridge strength).
fn fit_linear(
    model: TrainedModel,
    linear: &super::spec::LinearSpec,
    data: &Prepared,
    with_ic: bool,
    clock: &Clock,
    progress: &mut dyn FnMut(&EpochProgress),
    cancel: &CancelFlag,
) -> Result<TrainOutcome> {
    let ic = |s: &Split| with_ic.then(|| s.ic.shallow_clone());
    let (tic, vic) = (ic(&data.train), ic(&data.val));
    let (tried, kept) = super::linear::fit_model(
        model.var_store(),
        linear,
        (&data.train.eta, tic.as_ref(), &data.train.y),
        (&data.val.eta, vic.as_ref(), &data.val.y),
        cancel,
    )?;
    let seconds = clock.seconds();
    let history: Vec<EpochProgress> = tried
        .iter()
        .enumerate()
        .map(|(i, &(ridge, val_loss))| EpochProgress {
            epoch: i + 1,
            iteration: i + 1,
            train_loss: f64::NAN,
            val_loss,
            lr: ridge,
            seconds,
            best_epoch: kept + 1,
            cpu_seconds: clock.cpu_used(),
            val_rel_l2: vec![],
            val_fluct_rel_l2: vec![],
        })
        .collect();
    for p in &history {
        progress(p);
    }
    let k = model.net().prefix_len() as i64;
    let per_response = test_metrics(&model, &data.raw_train, &data.raw_test, with_ic, k)?;
    Ok(TrainOutcome {
        point_weights: None,
        model,
        test: per_response[0].test.clone(),
        trivial_test: per_response[0].trivial_test.clone(),
        per_response,
        cpu_seconds: clock.cpu_used(),
        best_epoch: kept + 1,
        epochs: history.len(),
        iterations: history.len(),
        train_seconds: clock.seconds(),
        history,
        split_sizes: data.sizes,
    })
}

/// Self-adaptive point weights: lam in their own store, weight sin^2(2 pi lam) in [0, 1] (the paper's
/// SA-WNO code), plain gradient ascent so a point's weight rises in proportion to its error (Adam
/// would move every point at the same rate whatever its error).
struct SelfAdaptive {
    _store: nn::VarStore,
    lambda: Tensor,
    opt: nn::Optimizer,
    points: i64,
}

impl SelfAdaptive {
    fn new(model: &TrainedModel, train: &Split, with_ic: bool, lr: f64) -> Result<SelfAdaptive> {
        let k = model.net().prefix_len() as i64;
        let points = tch::no_grad(|| {
            let rows = Tensor::from_slice(&[0i64]);
            let (e, y) = (
                train.eta.index_select(0, &rows),
                train.y.index_select(0, &rows),
            );
            let c = with_ic.then(|| train.ic.index_select(0, &rows));
            let p = (k > 0).then(|| y.narrow(1, 0, k));
            let inputs = Inputs {
                eta: &e,
                ic: c.as_ref(),
                prefix: p.as_ref(),
            };
            model.net().pointwise_error(&inputs, &y, false).size()[0]
        });
        let store = nn::VarStore::new(tch::Device::Cpu);
        let lambda = store
            .root()
            .var("lambda", &[points], nn::Init::Const(SA_LAM0));
        let opt = nn::Sgd::default().build(&store, lr)?;
        Ok(SelfAdaptive {
            _store: store,
            lambda,
            opt,
            points,
        })
    }

    fn weigh(&self, err: Tensor) -> Tensor {
        err * sa_weight(&self.lambda)
    }

    /// Ascent on lam after the loss's backward pass: negate its gradient, then an ordinary descent
    /// step. The loss is a mean over points; scaling by their number makes the step per unit of a
    /// point's own error (the authors' code sums over time).
    fn ascend(&mut self) {
        let scale = -(self.points as f64);
        tch::no_grad(|| {
            let _ = self.lambda.grad().g_mul_scalar_(scale);
        });
        self.opt.step();
    }

    fn weights(&self) -> Result<Vec<f64>> {
        Ok(Vec::<f64>::try_from(
            sa_weight(&self.lambda).to_kind(Kind::Double),
        )?)
    }
}

/// The best epoch so far by validation loss, and a copy of its weights (the model tested at the end).
struct BestEpoch {
    score: f64,
    epoch: usize,
    weights: std::collections::HashMap<String, Tensor>,
}

impl BestEpoch {
    fn offer(&mut self, score: f64, epoch: usize, model: &TrainedModel) {
        if score < self.score {
            *self = BestEpoch {
                score,
                epoch,
                weights: model.snapshot(),
            };
        }
    }
}

/// Where a training stands: epochs and optimiser steps run, the best epoch, the history, and the batch
/// order's generator (replayed on resume so the remaining epochs see the same batches).
struct Progress {
    epoch: usize,
    iteration: usize,
    best: BestEpoch,
    history: Vec<EpochProgress>,
    rng: ChaCha8Rng,
    order: Vec<i64>,
}

impl Progress {
    fn fresh(model: &TrainedModel, n_train: usize, seed: u64) -> Progress {
        Progress {
            epoch: 0,
            iteration: 0,
            best: BestEpoch {
                score: f64::INFINITY,
                epoch: 0,
                weights: model.snapshot(),
            },
            history: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(seed),
            order: (0..n_train as i64).collect(),
        }
    }

    fn done(&self, budget: Budget) -> bool {
        match budget {
            Budget::Epochs(e) => self.epoch >= e,
            Budget::Iterations(i) => self.iteration >= i,
        }
    }

    fn restore(
        &mut self,
        saved: super::resume::Saved,
        model: &mut TrainedModel,
        sa: Option<&mut SelfAdaptive>,
    ) -> Result<()> {
        model.restore(&saved.current)?;
        if let (Some(sa), Some(l)) = (sa, saved.lambda.as_ref()) {
            tch::no_grad(|| sa.lambda.f_copy_(l))?;
        }
        for _ in 0..saved.epoch {
            self.order.shuffle(&mut self.rng);
        }
        self.epoch = saved.epoch;
        self.iteration = saved.iteration;
        self.best = BestEpoch {
            score: saved.best_score,
            epoch: saved.best_epoch,
            weights: saved.best,
        };
        self.history = saved.history;
        Ok(())
    }
}

/// Saves the resumable state at epoch boundaries, at most every `config.interval`.
struct Saver<'a> {
    config: &'a ResumeConfig,
    last: Instant,
}

impl Saver<'_> {
    fn maybe_save(
        &mut self,
        spec: &ModelSpec,
        options: &TrainOptions,
        fingerprint: &str,
        run: &Progress,
        model: &TrainedModel,
        sa: Option<&SelfAdaptive>,
    ) -> Result<()> {
        if self.last.elapsed() < self.config.interval {
            return Ok(());
        }
        let current = model.snapshot();
        super::resume::save(
            &self.config.dir,
            &super::resume::ToSave {
                spec,
                options,
                fingerprint,
                epoch: run.epoch,
                iteration: run.iteration,
                best_score: run.best.score,
                best_epoch: run.best.epoch,
                history: &run.history,
                current: &current,
                best: &run.best.weights,
                lambda: sa.map(|s| &s.lambda),
            },
        )?;
        self.last = Instant::now();
        Ok(())
    }
}

/// One epoch of mini-batch steps: what every epoch shares.
struct BatchStep<'a> {
    options: &'a TrainOptions,
    with_ic: bool,
    /// Prefix length of autoregressive kinds (their first k true values are inputs).
    k: i64,
    clock: &'a Clock,
    cancel: &'a CancelFlag,
}

impl BatchStep<'_> {
    /// Runs one pass over the shuffled training split (cut short by an iteration budget or a spent
    /// cap); returns the mean training loss and the last learning rate.
    fn epoch(
        &self,
        model: &TrainedModel,
        opt: &mut nn::Optimizer,
        mut sa: Option<&mut SelfAdaptive>,
        train: &Split,
        run: &mut Progress,
        stepped: &mut bool,
    ) -> Result<(f64, f64)> {
        let options = self.options;
        let n_train = train.len() as usize;
        let bs = options.batch_size.min(n_train);
        run.order.shuffle(&mut run.rng);
        let perm = Tensor::from_slice(&run.order);
        let mut loss_sum = Tensor::zeros([], (Kind::Float, tch::Device::Cpu));
        let mut batches = 0;
        let mut lr = options.schedule.at(run.epoch, run.iteration);
        for start in (0..n_train).step_by(bs) {
            if self.cancel.load(Ordering::Relaxed) {
                return Err(OperatorError::Cancelled);
            }
            lr = options.schedule.at(run.epoch, run.iteration);
            opt.set_lr(lr);
            let rows = perm.narrow(0, start as i64, bs.min(n_train - start) as i64);
            let (e, y) = (
                train.eta.index_select(0, &rows),
                train.y.index_select(0, &rows),
            );
            let c = self.with_ic.then(|| train.ic.index_select(0, &rows));
            let p = (self.k > 0).then(|| y.narrow(1, 0, self.k));
            let inputs = Inputs {
                eta: &e,
                ic: c.as_ref(),
                prefix: p.as_ref(),
            };
            let (err, target) = model.net().sample_error(&inputs, &y, true);
            let err = match sa.as_deref() {
                Some(s) => s.weigh(err),
                None => err,
            };
            let loss = match options.loss {
                Loss::Mse => err.mean(Kind::Float),
                Loss::RelL2 => (err.sum_dim_intlist(1, false, Kind::Float)
                    / target
                        .square()
                        .sum_dim_intlist(1, false, Kind::Float)
                        .clamp_min(1e-12))
                .sqrt()
                .mean(Kind::Float),
            };
            opt.zero_grad();
            if let Some(s) = sa.as_deref_mut() {
                s.opt.zero_grad();
            }
            loss.backward();
            if let Some(c) = options.grad_clip {
                opt.clip_grad_norm(c);
            }
            opt.step();
            if let Some(s) = sa.as_deref_mut() {
                s.ascend();
            }
            loss_sum += loss.detach();
            batches += 1;
            run.iteration += 1;
            *stepped = true;
            if matches!(options.budget, Budget::Iterations(max) if run.iteration >= max)
                || self.clock.out_of_time()
            {
                break;
            }
        }
        Ok((loss_sum.double_value(&[]) / batches.max(1) as f64, lr))
    }
}

/// The model's and the trivial predictor's (the training mean at each time step) test metrics of each
/// response, physical units.
fn test_metrics(
    model: &TrainedModel,
    raw_train: &Split,
    raw_test: &Split,
    with_ic: bool,
    k: i64,
) -> Result<Vec<ResponseMetrics>> {
    let prefix = (k > 0).then(|| raw_test.y.narrow(1, 0, k));
    let pred = model.predict_tensor(
        &raw_test.eta,
        with_ic.then_some(&raw_test.ic),
        prefix.as_ref(),
    )?;
    let mean_curve = raw_train
        .y
        .mean_dim(0, true, Kind::Float)
        .expand_as(&raw_test.y);
    let nt = model.spec().io().nt as i64;
    Ok(model
        .responses()
        .into_iter()
        .enumerate()
        .map(|(i, response)| {
            let block = |t: &Tensor| t.narrow(1, i as i64 * nt, nt);
            let truth = block(&raw_test.y);
            ResponseMetrics {
                response,
                test: evaluate(&block(&pred), &truth),
                trivial_test: evaluate(&block(&mean_curve), &truth),
            }
        })
        .collect())
}

/// Unweighted mean squared error on a split, normalised units: of the training objective, except for
/// autoregressive kinds (`prefix_len` k > 0), whose best epoch is chosen on the error of the rollout
/// they are used with (from the first k true values), not on the teacher-forced objective. Also the
/// mean relative L2 error per record of each response, physical units, of the record and of its
/// fluctuation about its own mean.
fn eval_loss(model: &TrainedModel, s: &Split, with_ic: bool, k: i64) -> (f64, Vec<f64>, Vec<f64>) {
    let norm = &model.meta.normalizer;
    let r = model.spec().io().outputs as i64;
    tch::no_grad(|| {
        let n = s.len();
        let mut total = 0f64;
        let mut rel = Tensor::zeros([r], (Kind::Double, tch::Device::Cpu));
        let mut fluct = Tensor::zeros([r], (Kind::Double, tch::Device::Cpu));
        let mut start = 0;
        while start < n {
            let len = 256.min(n - start);
            let (e, y) = (s.eta.narrow(0, start, len), s.y.narrow(0, start, len));
            let c = with_ic.then(|| s.ic.narrow(0, start, len));
            let p = (k > 0).then(|| y.narrow(1, 0, k));
            let inputs = Inputs {
                eta: &e,
                ic: c.as_ref(),
                prefix: p.as_ref(),
            };
            let out = model.net().forward(&inputs, false);
            let mse = if k > 0 {
                (&out - &y)
                    .narrow(1, k, y.size()[1] - k)
                    .square()
                    .mean(Kind::Float)
            } else {
                model
                    .net()
                    .pointwise_error(&inputs, &y, false)
                    .mean(Kind::Float)
            };
            total += mse.double_value(&[]) * len as f64;
            let blocks = |t: &Tensor| {
                norm.decode_response(t)
                    .to_kind(Kind::Double)
                    .reshape([len, r, -1])
            };
            let (pred, truth) = (blocks(&out), blocks(&y));
            let rel_sum = |p: &Tensor, t: &Tensor| {
                ((p - t).square().sum_dim_intlist(2, false, Kind::Double)
                    / t.square()
                        .sum_dim_intlist(2, false, Kind::Double)
                        .clamp_min(1e-30))
                .sqrt()
                .sum_dim_intlist(0, false, Kind::Double)
            };
            let centred = |t: &Tensor| t - t.mean_dim(2, true, Kind::Double);
            rel += rel_sum(&pred, &truth);
            fluct += rel_sum(&centred(&pred), &centred(&truth));
            start += len;
        }
        let per = |t: Tensor| Vec::<f64>::try_from(t / n as f64).unwrap_or_default();
        (total / n as f64, per(rel), per(fluct))
    })
}
