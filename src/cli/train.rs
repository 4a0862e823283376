//! `seakeep train`: a dataset file in, a checkpoint directory out; the last stdout line is one JSON
//! object with the final test metrics.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use serde_json::json;

use super::progress::Progress;
use seakeep::dataset::{self, Response};
use seakeep::jobs::train::{DatasetShape, NormalizerMode, Parent, TrainRequest};
use seakeep::jobs::trial::{train_trial, Trial};
use seakeep::operators::{self, Budget, ModelSpec, TrainOptions, Training};

#[derive(Debug, clap::Args)]
pub struct TrainArgs {
    /// Dataset file (NPZ, .mat, JSON or CSV; for the paper's .mat layout its u_* arrays are --response).
    #[arg(long)]
    pub data: PathBuf,
    /// surge, heave, pitch or tension.
    #[arg(long)]
    pub response: String,
    /// Model kind: deeponet, pod-deeponet, deeponet-history, sa-deeponet, w-deeponet, fno, wno, sa-wno, gru, linear.
    #[arg(long, required_unless_present = "from_model")]
    pub model: Option<String>,
    /// Fine-tune: start from this checkpoint directory's weights (its spec is trained).
    #[arg(long)]
    pub from_model: Option<PathBuf>,
    /// With --from-model: keep its normaliser or refit one on --data.
    #[arg(long, value_enum, requires = "from_model")]
    pub normalizer: Option<NormalizerArg>,
    /// paper (the paper's tables), paper-caseN, or small.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// A model spec JSON file (overrides the preset's network).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Training options JSON file (budget, batch_size, schedule, ...), overriding the preset's.
    #[arg(long)]
    pub training: Option<PathBuf>,
    #[command(flatten)]
    pub adjust: Adjustments,
    /// Arithmetic of the training steps: f32, or bf16 (fno, deeponet, sa-deeponet, pod-deeponet: mixed
    /// precision, the weights, optimiser and loss in f32 and each step's matrix products in bfloat16;
    /// faster on CPUs with AMX or AVX-512 BF16, emulated and far slower without, and a warning says
    /// so). Validation, test and the checkpoint's predictions are f32.
    #[arg(long)]
    pub precision: Option<operators::Precision>,
    /// Seed of the split, the initial weights and the batch order.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// libtorch threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    #[arg(long)]
    pub out: PathBuf,
}

/// What `seakeep train` and `seakeep study` change of the preset's training, as the HTTP requests'
/// fields of the same names do (`jobs::train::TrainRequest`, `jobs::study::StudyRequest`).
#[derive(Debug, Clone, Copy, clap::Args)]
pub struct Adjustments {
    /// Epochs to train (the preset's budget otherwise; not with --iterations).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Optimiser steps to train (the preset's budget otherwise; not with --epochs).
    #[arg(long)]
    pub iterations: Option<usize>,
    #[arg(long)]
    pub batch_size: Option<usize>,
    /// Constant learning rate (replaces the preset's schedule).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Stop after this many epochs without a better validation loss.
    #[arg(long)]
    pub patience: Option<usize>,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum NormalizerArg {
    Keep,
    Refit,
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let response = Response::parse(&args.response).with_context(|| {
        format!(
            "--response must be surge, heave, pitch or tension, got {}",
            args.response
        )
    })?;
    let opts = dataset::ReadOptions {
        mat_response: Some(response),
        ..Default::default()
    };
    let ds = dataset::read_path_with(&args.data, &opts)
        .with_context(|| format!("reading {}", args.data.display()))?;
    if !ds.responses.contains_key(&response) {
        anyhow::bail!(
            "{} has no '{}' records",
            args.data.display(),
            response.name()
        );
    }
    let spec = match &args.config {
        Some(p) => Some(ModelSpec::from_json(
            &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )?),
        None => None,
    };
    let training: Option<TrainOptions> = match &args.training {
        Some(p) => Some(
            serde_json::from_str(
                &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            )
            .with_context(|| format!("{} is not valid training options", p.display()))?,
        ),
        None => None,
    };
    let parent = match &args.from_model {
        Some(dir) => Some(Parent {
            id: dir.display().to_string(),
            model: operators::load_checkpoint(dir)
                .with_context(|| format!("--from-model {}", dir.display()))?,
        }),
        None => None,
    };
    let request = TrainRequest {
        dataset_id: String::new(),
        response: Some(response),
        responses: None,
        model: args.model.clone(),
        preset: args.preset.clone(),
        spec,
        training,
        epochs: args.adjust.epochs,
        iterations: args.adjust.iterations,
        batch_size: args.adjust.batch_size,
        learning_rate: args.adjust.lr,
        patience: args.adjust.patience,
        precision: args.precision,
        seed: args.seed,
        trials: 1,
        name: None,
        from_model: parent.as_ref().map(|p| p.id.clone()),
        normalizer: args.normalizer.map(|n| match n {
            NormalizerArg::Keep => NormalizerMode::Keep,
            NormalizerArg::Refit => NormalizerMode::Refit,
        }),
    };
    if args.precision == Some(operators::Precision::Bf16) && !operators::native_bf16() {
        eprintln!("warning: --precision bf16: {}", operators::NO_NATIVE_BF16);
    }
    let threads = seakeep::config::or_cores(args.threads);
    let shape = DatasetShape {
        nt: ds.nt(),
        varying_ic: ds.ic.iter().any(|v| *v != 0.0),
    };
    let resolved = request
        .resolve_with(shape, Some(threads), parent.as_ref())
        .map_err(|e| anyhow::anyhow!(e))?;
    let total = match resolved.options.budget {
        Budget::Epochs(e) => e,
        Budget::Iterations(i) => i,
    };
    let bar = Progress::new("train");
    let cancel = AtomicBool::new(false);
    let mut progress = |p: &operators::EpochProgress| {
        let done = match resolved.options.budget {
            Budget::Epochs(_) => p.epoch,
            Budget::Iterations(_) => p.iteration,
        };
        bar.update(
            done,
            total,
            &format!("train {:.3e} val {:.3e}", p.train_loss, p.val_loss),
        );
    };
    let warm = parent.as_ref().map(|p| operators::WarmStart {
        from: &p.model,
        keep_normalizer: request.normalizer.unwrap_or_default() == NormalizerMode::Keep,
    });
    let plan = Training {
        dataset: &ds,
        responses: &[response],
        spec: &resolved.spec,
        options: &resolved.options,
        start: operators::StartFrom {
            resume: None,
            warm: warm.as_ref(),
        },
    };
    let Trial {
        outcome, report, ..
    } = train_trial(&plan, &mut progress, &cancel)?;
    bar.finish();
    operators::save_checkpoint(&outcome.model, &args.out)
        .with_context(|| format!("writing {}", args.out.display()))?;
    // The loss curve beside the weights, for `seakeep plot loss --history`.
    let history = args.out.join(super::plot::HISTORY_FILE);
    seakeep::dataset::atomic::write_atomic(&history, &serde_json::to_vec(&outcome.history)?)
        .with_context(|| format!("writing {}", history.display()))?;
    // The trial's report (the API's `test_metrics`), with what this command adds.
    let mut line = report.to_json();
    line["kind"] = json!(resolved.spec.kind());
    line["response"] = json!(response.name());
    line["train_seconds"] = json!(outcome.train_seconds);
    line["checkpoint"] = json!(args.out);
    line["from_model"] = json!(request.from_model.as_ref().map(|m| json!({
        "checkpoint": m, "normalizer": request.normalizer.unwrap_or_default().name(),
    })));
    println!("{line}");
    Ok(())
}
