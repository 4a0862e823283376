//! `seakeep plot`: the dashboard's figures as SVG files from the command line.
//! - `seakeep plot loss --run R [--run R2 ...] [--data-dir ./var] --out loss.svg`: training and validation
//!   loss against epoch of one or several runs of a server's store (read-only, so beside a live server),
//!   or `--history CKPT_DIR` for a checkpoint written by `seakeep train`.
//! - `seakeep plot prediction --model CKPT_DIR --data FILE --record I --out pred.svg`: the model's
//!   prediction of one record against the truth, and the pointwise error.

use std::path::{Path, PathBuf};

use anyhow::Context;

use seakeep::dataset::{self, Response};
use seakeep::figures::{self, Panel, Series};
use seakeep::operators::{self, EpochProgress};
use seakeep::store::Store;

/// The loss history `seakeep train` writes next to a checkpoint's weights.
pub const HISTORY_FILE: &str = "history.json";

#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    #[command(subcommand)]
    pub what: Plot,
}

#[derive(Debug, clap::Subcommand)]
pub enum Plot {
    /// Training and validation loss against epoch (log scale).
    Loss {
        /// Run id in the server's store; repeat to overlay several runs.
        #[arg(long)]
        run: Vec<String>,
        /// The server's data directory (with --run).
        #[arg(long, default_value = "./var")]
        data_dir: PathBuf,
        /// A checkpoint directory from `seakeep train` (its history.json), instead of --run.
        #[arg(long, conflicts_with = "run")]
        history: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Predicted against true response of one record, with the pointwise error.
    Prediction {
        /// Checkpoint directory (from `seakeep train`, or an unzipped /v1/models/{id}/checkpoint).
        #[arg(long)]
        model: PathBuf,
        /// Dataset file holding the record and its true response.
        #[arg(long)]
        data: PathBuf,
        /// Record index in the dataset.
        #[arg(long)]
        record: usize,
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn run(args: PlotArgs) -> anyhow::Result<()> {
    let (svg, out) = match args.what {
        Plot::Loss {
            run,
            data_dir,
            history,
            out,
        } => {
            let curves = match history {
                Some(dir) => vec![checkpoint_history(&dir)?],
                None => {
                    anyhow::ensure!(
                        !run.is_empty(),
                        "give --run RUN_ID (repeatable) or --history DIR"
                    );
                    runs_history(&data_dir, &run)?
                }
            };
            (loss_figure(&curves), out)
        }
        Plot::Prediction {
            model,
            data,
            record,
            out,
        } => (prediction_figure(&model, &data, record)?, out),
    };
    dataset::atomic::write_atomic(&out, svg.as_bytes())
        .with_context(|| format!("writing {}", out.display()))?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

/// (label, [(epoch, train loss, validation loss)]).
type Curve = (String, Vec<(f64, f64, f64)>);

fn checkpoint_history(dir: &Path) -> anyhow::Result<Curve> {
    let path = if dir.is_dir() {
        dir.join(HISTORY_FILE)
    } else {
        dir.to_path_buf()
    };
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "reading {} (checkpoints from `seakeep train` carry it)",
            path.display()
        )
    })?;
    let history: Vec<EpochProgress> = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a loss history", path.display()))?;
    let label = dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "run".into());
    Ok((
        label,
        history
            .iter()
            .map(|h| (h.epoch as f64, h.train_loss, h.val_loss))
            .collect(),
    ))
}

fn runs_history(data_dir: &Path, runs: &[String]) -> anyhow::Result<Vec<Curve>> {
    anyhow::ensure!(
        data_dir.join(seakeep::store::DATABASE_FILE).is_file(),
        "{} holds no seakeep store (pass the server's --data-dir)",
        data_dir.display()
    );
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()?;
    rt.block_on(async {
        let store = Store::open_read_only(data_dir).await?;
        let mut out = Vec::new();
        for id in runs {
            let run = store
                .run(id)
                .await?
                .with_context(|| format!("no run with id '{id}' in {}", data_dir.display()))?;
            let points = store.metric_history(id, None, None, 1_000_000).await?;
            let mut by_step: std::collections::BTreeMap<i64, (f64, f64)> = Default::default();
            for p in points {
                let e = by_step.entry(p.step).or_insert((f64::NAN, f64::NAN));
                match p.name.as_str() {
                    "train_loss" => e.0 = p.value,
                    "val_loss" => e.1 = p.value,
                    _ => {}
                }
            }
            let short = &id[id.len().saturating_sub(8)..];
            out.push((
                format!("{} {} {short}", run.kind, run.response),
                by_step
                    .into_iter()
                    .map(|(s, (t, v))| (s as f64, t, v))
                    .collect(),
            ));
        }
        Ok(out)
    })
}

fn loss_figure(curves: &[Curve]) -> String {
    let mut series = Vec::new();
    for (k, (label, c)) in curves.iter().enumerate() {
        let color = figures::PALETTE[k % figures::PALETTE.len()];
        let x: Vec<f64> = c.iter().map(|p| p.0).collect();
        series.push(
            Series::new(
                format!("{label} val"),
                x.clone(),
                c.iter().map(|p| p.2).collect(),
            )
            .color(color),
        );
        series.push(
            Series::new(format!("{label} train"), x, c.iter().map(|p| p.1).collect())
                .color(color)
                .dashed(),
        );
    }
    let panel = Panel {
        title: "Loss (normalised MSE) against epoch".into(),
        x_label: "epoch".into(),
        y_label: "loss".into(),
        series,
        log_y: true,
    };
    figures::svg(&[panel], 1000.0, 420.0)
}

fn prediction_figure(model_dir: &Path, data: &Path, record: usize) -> anyhow::Result<String> {
    let model = operators::load_checkpoint(model_dir)
        .with_context(|| format!("loading the checkpoint {}", model_dir.display()))?;
    let response: Response = model.meta.response;
    let opts = dataset::ReadOptions {
        mat_response: Some(response),
        ..Default::default()
    };
    let ds = dataset::read_path_with(data, &opts)
        .with_context(|| format!("reading {}", data.display()))?;
    anyhow::ensure!(
        record < ds.len(),
        "{} has {} records; no record {record}",
        data.display(),
        ds.len()
    );
    let truth_all = ds.responses.get(&response).with_context(|| {
        format!(
            "{} has no '{}' records to compare with",
            data.display(),
            response.name()
        )
    })?;
    let truth = ds.row(truth_all, record);
    let varying = model.spec().io().initial_conditions;
    let ic = &ds.ic[record * 6..record * 6 + 6];
    let prefix = &truth[..model.prefix_len().min(truth.len())];
    let pred = operators::predict_with_prefix(
        &model,
        ds.row(&ds.eta, record),
        1,
        varying.then_some(ic),
        (!prefix.is_empty()).then_some(prefix),
    )?;
    let f64s = |v: &[f32]| v.iter().map(|x| *x as f64).collect::<Vec<_>>();
    let err: Vec<f64> = pred
        .iter()
        .zip(truth)
        .map(|(p, y)| (p - y) as f64)
        .collect();
    let mse = err.iter().map(|e| e * e).sum::<f64>() / err.len().max(1) as f64;
    let unit = response.unit();
    let kind = model.spec().kind();
    let panels = [
        Panel {
            title: format!(
                "{kind}, {}: record {record} (Hs {} m, Tz {} s), MSE {mse:.3e} {unit}²",
                response.name(),
                ds.hs[record],
                ds.tz[record]
            ),
            x_label: "t (s)".into(),
            y_label: format!("{} ({unit})", response.name()),
            series: vec![
                Series::new("truth", ds.t.clone(), f64s(truth)).color("#000000"),
                Series::new("predicted", ds.t.clone(), f64s(&pred))
                    .color(figures::PALETTE[0])
                    .dashed(),
            ],
            log_y: false,
        },
        Panel {
            title: "Pointwise error, predicted − true".into(),
            x_label: "t (s)".into(),
            y_label: format!("error ({unit})"),
            series: vec![Series::new("error", ds.t.clone(), err).color(figures::PALETTE[3])],
            log_y: false,
        },
    ];
    Ok(figures::svg(&panels, 1000.0, 320.0))
}
