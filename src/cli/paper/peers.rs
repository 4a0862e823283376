//! The peer comparison of `seakeep bench paper --peers`: the paper-preset FNO and GRU trained for the same
//! number of epochs, on the same exported case dataset (the cached NPZ), by seakeep and by eager PyTorch
//! (`bench/peers/paper_peer.py`), back to back; accuracy and epoch time side by side as ratios.

use std::fmt::Write as _;
use std::process::Command;
use std::sync::atomic::AtomicBool;

use anyhow::Context;

use super::{CaseData, PaperArgs};
use crate::cli::bench::median;
use seakeep::dataset::Response;
use seakeep::operators::{self, preset, Budget};

#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
pub struct Side {
    pub params: i64,
    pub epochs: usize,
    pub train_s: f64,
    pub epoch_s_median: f64,
    pub test_mse: f64,
    pub test_rel_l2: f64,
}

pub struct PeerRow {
    pub kind: String,
    pub ours: Side,
    pub theirs: Result<Side, String>,
}

pub struct PeerReport {
    pub case: u8,
    pub response: Response,
    pub n_train: usize,
    pub n_test: usize,
    pub threads: usize,
    pub rows: Vec<PeerRow>,
}

/// Epoch times without the first (warm-up: first allocations, lazy set-up) when there are three or more.
pub fn steady(mut epochs: Vec<f64>) -> Vec<f64> {
    if epochs.len() >= 3 {
        epochs.remove(0);
    }
    epochs
}

pub fn run(args: &PaperArgs, data: &[CaseData], cancel: &AtomicBool) -> anyhow::Result<PeerReport> {
    let (case, response) = args
        .peer_on
        .split_once(':')
        .with_context(|| format!("--peer-on must be CASE:RESPONSE, got '{}'", args.peer_on))?;
    let case: u8 = case.parse().context("--peer-on case")?;
    let response = super::parse_response(response)?;
    anyhow::ensure!(
        case <= 5,
        "the PyTorch peer covers zero initial conditions (cases 1-5) only"
    );
    let d = data
        .iter()
        .find(|d| d.case == case && d.response == response)
        .with_context(|| {
            format!(
                "--peer-on {case}:{} is not among the cases and responses run",
                response.name()
            )
        })?;
    let mut rows = Vec::new();
    for (kind, epochs) in [("fno", args.peer_fno_epochs), ("gru", args.peer_gru_epochs)] {
        eprintln!(
            "peer: {kind} on case {case} {} for {epochs} epochs: seakeep",
            response.name()
        );
        let p = preset(
            kind,
            &format!("paper-case{case}"),
            response,
            d.ds.nt(),
            false,
        )?;
        let mut o = p.options.clone();
        o.budget = Budget::Epochs(epochs.max(1));
        o.seed = args.seed;
        o.threads = Some(args.threads);
        o.max_seconds = None;
        let out = operators::train(&d.ds, response, &p.spec, &o, &mut |_| {}, cancel)?;
        let mut last = 0.0;
        let per_epoch: Vec<f64> = out
            .history
            .iter()
            .map(|h| {
                let dt = h.seconds - last;
                last = h.seconds;
                dt
            })
            .collect();
        let ours = Side {
            params: out.model.parameters(),
            epochs: out.epochs,
            train_s: out.train_seconds,
            epoch_s_median: median(steady(per_epoch)),
            test_mse: out.test.mse,
            test_rel_l2: out.test.rel_l2,
        };
        eprintln!("peer: {kind}: PyTorch");
        let theirs = pytorch(args, d, kind, case, response, epochs);
        if let Err(e) = &theirs {
            eprintln!("peer: {kind}: PyTorch failed: {e}");
        }
        rows.push(PeerRow {
            kind: kind.to_string(),
            ours,
            theirs,
        });
    }
    Ok(PeerReport {
        case,
        response,
        n_train: d.sizes[0],
        n_test: d.sizes[2],
        threads: args.threads,
        rows,
    })
}

fn pytorch(
    args: &PaperArgs,
    d: &CaseData,
    kind: &str,
    case: u8,
    response: Response,
    epochs: usize,
) -> Result<Side, String> {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/peers/paper_peer.py");
    let out = Command::new(&args.peer_python)
        .arg(&script)
        .arg(&d.path)
        .args(["--response", response.name(), "--kind", kind])
        .args(["--case", &case.to_string(), "--epochs", &epochs.to_string()])
        .args([
            "--threads",
            &args.threads.to_string(),
            "--seed",
            &args.seed.to_string(),
        ])
        .output()
        .map_err(|e| {
            format!(
                "running {}: {e} (make the venv with bench/peers/setup.sh)",
                args.peer_python.display()
            )
        })?;
    if !out.status.success() {
        return Err(format!(
            "{} exited with {}: {}",
            script.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().unwrap_or_default();
    serde_json::from_str(line).map_err(|e| format!("peer output '{line}': {e}"))
}

impl PeerReport {
    pub fn markdown(&self) -> String {
        let mut md = String::new();
        let _ = writeln!(md, "## Against PyTorch on the same data\n");
        let _ = writeln!(
            md,
            "The paper-preset FNO and GRU trained by seakeep and by eager PyTorch 2.13 \
             (`bench/peers/paper_peer.py`: the same layers and parameter counts, the same normalisation, \
             optimiser, batch size and best-validation selection), one after the other in this run, on the \
             exported case {} {} dataset ({} training, {} test records), {} threads each, the same number \
             of epochs. Speed-up = PyTorch's median epoch time / seakeep's; MSE ratio = seakeep's / \
             PyTorch's (below 1: seakeep more accurate). One seed: the accuracy ratio carries the \
             trial-to-trial spread of the tables above.\n",
            self.case,
            self.response.name(),
            self.n_train,
            self.n_test,
            self.threads
        );
        let _ = writeln!(
            md,
            "| kind | params (seakeep / PyTorch) | epochs | epoch s seakeep | epoch s PyTorch | speed-up | test MSE seakeep | test MSE PyTorch | MSE ratio | rel L2 seakeep / PyTorch |\n|---|---|---|---|---|---|---|---|---|---|"
        );
        for r in &self.rows {
            match &r.theirs {
                Ok(t) => {
                    let _ = writeln!(
                        md,
                        "| {} | {} / {} | {} | {:.3} | {:.3} | ×{:.2} | {:.3e} | {:.3e} | {:.2} | {:.3} / {:.3} |",
                        r.kind,
                        r.ours.params,
                        t.params,
                        r.ours.epochs,
                        r.ours.epoch_s_median,
                        t.epoch_s_median,
                        t.epoch_s_median / r.ours.epoch_s_median,
                        r.ours.test_mse,
                        t.test_mse,
                        r.ours.test_mse / t.test_mse,
                        r.ours.test_rel_l2,
                        t.test_rel_l2
                    );
                }
                Err(e) => {
                    let _ = writeln!(
                        md,
                        "| {} | {} / – | {} | {:.3} | – | – | {:.3e} | – | – | PyTorch failed: {} |",
                        r.kind,
                        r.ours.params,
                        r.ours.epochs,
                        r.ours.epoch_s_median,
                        r.ours.test_mse,
                        e.replace('|', "/").replace('\n', " ")
                    );
                }
            }
        }
        md
    }
}
