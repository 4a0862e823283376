//! `seakeep predict`: a checkpoint directory and wave records in, predicted responses (NPZ) out.

use std::path::PathBuf;

use anyhow::Context;

use seakeep::dataset::{self, Limits};
use seakeep::operators;

#[derive(Debug, clap::Args)]
pub struct PredictArgs {
    /// Checkpoint directory written by `seakeep train` (or unzipped from the server).
    #[arg(long)]
    pub model: PathBuf,
    /// Input file with `eta` [N, nt] (NPZ, .mat or JSON), and `ic` [N, 6] for varying-IC models.
    #[arg(long)]
    pub input: PathBuf,
    /// libtorch threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Arithmetic: f32, or bf16 (the FNO's matrix products in bfloat16: faster on CPUs with AMX or
    /// AVX-512 BF16, relative L2 error within 1 % of f32's on a trained paper FNO; other kinds use f32).
    /// Without either, bf16 is emulated and far slower, and a warning says so.
    #[arg(long, default_value = "f32")]
    pub precision: operators::Precision,
    /// Output NPZ with `t` and the predicted response array.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(args: PredictArgs) -> anyhow::Result<()> {
    if let Some(t) = args.threads {
        tch::set_num_threads(t.max(1) as i32);
    }
    let mut model = operators::load_checkpoint(&args.model)?;
    model.set_precision(args.precision);
    if args.precision == operators::Precision::Bf16 && !operators::native_bf16() {
        eprintln!("warning: --precision bf16: {}", operators::NO_NATIVE_BF16);
    }
    // Only predicted with from here: what every call would rebuild from the weights is built once.
    model.prepare_for_inference();
    let input = dataset::read_inputs_path(&args.input, &Limits::default())
        .with_context(|| format!("reading {}", args.input.display()))?;
    let nt = model.spec().io().nt;
    if input.nt != nt {
        anyhow::bail!(
            "the model takes records of {nt} points; {} has {}",
            args.input.display(),
            input.nt
        );
    }
    let ic = if model.spec().io().initial_conditions {
        Some(input.ic.as_deref().with_context(|| {
            format!(
                "the model needs initial conditions: {} has no `ic` array [N, 6]",
                args.input.display()
            )
        })?)
    } else {
        None
    };
    let started = std::time::Instant::now();
    let pred = operators::predict(&model, &input.eta, input.n, ic)?;
    let seconds = started.elapsed().as_secs_f64();
    let t = input
        .t
        .clone()
        .unwrap_or_else(|| (0..nt).map(|i| i as f64 * model.meta.dt_s).collect());
    // `[n, outputs, nt]`: a multi-response model's records hold one block per response.
    let responses = model.responses();
    let per_response: Vec<(dataset::Response, Vec<f32>)> = responses
        .iter()
        .enumerate()
        .map(|(k, &r)| {
            seakeep::jobs::platform::output_block(&pred, input.n, responses.len(), nt, k)
                .map(|block| (r, block))
                .map_err(|e| anyhow::anyhow!("{e}"))
        })
        .collect::<anyhow::Result<_>>()?;
    let arrays: Vec<(dataset::Response, &[f32])> = per_response
        .iter()
        .map(|(r, v)| (*r, v.as_slice()))
        .collect();
    dataset::write_predictions(&args.out, &t, &arrays)
        .with_context(|| format!("writing {}", args.out.display()))?;
    let names: Vec<&str> = responses.iter().map(|r| r.name()).collect();
    eprintln!(
        "predicted {} for {} records in {:.3} s -> {}",
        names.join(", "),
        input.n,
        seconds,
        args.out.display()
    );
    Ok(())
}
