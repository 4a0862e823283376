//! Named presets: "paper" (and "paper-caseN") reproduce the supplementary tables S2-S9 of Cao et al. (2023)
//! per kind and response; "small" is a fast configuration for tests and smoke runs on short records.
//! Values the tables leave open (batch sizes, decay steps) come from the paper's code or the reference
//! FNO/WNO codes and are marked as such.
use super::spec::*;
use super::trainer::{Budget, Loss, LrSchedule, TrainOptions};
use super::{OperatorError, Result};
use crate::dataset::Response;

/// A spec with its training options and where the numbers come from.
#[derive(Debug, Clone)]
pub struct Preset {
    pub spec: ModelSpec,
    pub options: TrainOptions,
    pub source: &'static str,
}

/// Preset names understood by `preset`.
pub const PRESETS: [&str; 3] = ["paper", "paper-caseN (N = 1..10)", "small"];

/// `kind`: one of `KINDS`; `name`: "paper" (case 1 for zero ICs, case 6 for varying ICs), "paper-caseN",
/// or "small".
pub fn preset(
    kind: &str,
    name: &str,
    response: Response,
    nt: usize,
    initial_conditions: bool,
) -> Result<Preset> {
    if !KINDS.contains(&kind) {
        return Err(OperatorError::InvalidSpec(format!(
            "unknown model kind {kind:?}; expected one of {KINDS:?}"
        )));
    }
    let io = IoSpec::new(nt, initial_conditions);
    match name {
        "small" => Ok(small(kind, io)),
        "paper" => paper(kind, response, if initial_conditions { 6 } else { 1 }, nt),
        other => match other
            .strip_prefix("paper-case")
            .and_then(|c| c.parse::<u8>().ok())
        {
            Some(case) if (1..=10).contains(&case) => paper(kind, response, case, nt),
            _ => Err(OperatorError::InvalidSpec(format!(
                "unknown preset {other:?}; expected one of {PRESETS:?}"
            ))),
        },
    }
}

fn don(io: IoSpec, branch: &[usize], trunk: &[usize], trunk_last_activation: bool) -> DeepOnetSpec {
    DeepOnetSpec {
        io,
        branch: branch.to_vec(),
        trunk: trunk.to_vec(),
        ic_branch: vec![],
        activation: Activation::Sin,
        trunk_last_activation,
        time_span: 200.0,
    }
}

fn opts(
    budget: Budget,
    batch_size: usize,
    schedule: LrSchedule,
    weight_decay: f64,
) -> TrainOptions {
    TrainOptions {
        budget,
        batch_size,
        schedule,
        weight_decay,
        ..Default::default()
    }
}

/// Small networks that train in seconds on records of tens of points.
fn small(kind: &str, io: IoSpec) -> Preset {
    let nt = io.nt;
    let adam = |lr: f64, epochs: usize, bs: usize| {
        opts(Budget::Epochs(epochs), bs, LrSchedule::Constant { lr }, 0.0)
    };
    // The trunk's time span sets its frequency content (see DeepOnetSpec::time_span).
    let span = 100.0;
    let don = |io: IoSpec, b: &[usize], t: &[usize], last: bool| DeepOnetSpec {
        time_span: span,
        ..don(io, b, t, last)
    };
    let net = don(io.clone(), &[64, 64, 32], &[64, 64, 32], true);
    // Three levels of db4 give the coarsest coefficients a support of ~50 samples, the memory the
    // oscillator needs; the position-wise mixing of WNO learns a convolution more slowly than FNO.
    let wno = WnoSpec {
        io: io.clone(),
        width: 24,
        layers: 3,
        level: if nt >= 64 { 3 } else { 1 },
        wavelet: "db4".into(),
        activation: Activation::Gelu,
        head_width: 32,
        fine_details: FineDetails::PassThrough,
        learned_details: 1,
    };
    let (spec, options) = match kind {
        "deeponet" => (ModelSpec::Deeponet(net), adam(2e-3, 150, 32)),
        "pod-deeponet" => (
            ModelSpec::PodDeeponet(PodDeepOnetSpec {
                io,
                branch: vec![64, 64, 12],
                modes: 12,
                ic_branch: vec![],
                activation: Activation::Sin,
            }),
            adam(2e-3, 150, 32),
        ),
        "deeponet-history" => (
            ModelSpec::DeeponetHistory(HistoryDeepOnetSpec {
                net: don(io, &[64, 64, 32], &[64, 64, 32], true),
                history: 5,
                history_noise: 0.01,
            }),
            adam(2e-3, 150, 32),
        ),
        "sa-deeponet" => (
            ModelSpec::SaDeeponet(SaDeepOnetSpec {
                net,
                self_adaptive: SelfAdaptiveSpec { lr: 1e-3 },
            }),
            adam(2e-3, 150, 32),
        ),
        "w-deeponet" => (
            ModelSpec::WDeeponet(WDeepOnetSpec {
                net: don(io, &[64, 64, 32], &[64, 64, 32], false),
                wavelet: "db1".into(),
            }),
            adam(2e-3, 150, 32),
        ),
        "fno" => (
            ModelSpec::Fno(FnoSpec {
                io,
                width: 16,
                layers: 2,
                modes: (nt / 2 + 1).min(16),
                activation: Activation::Gelu,
                head_width: 32,
                padding_fraction: 0.0,
            }),
            adam(3e-3, 60, 16),
        ),
        "wno" => (ModelSpec::Wno(wno), adam(3e-3, 60, 16)),
        "sa-wno" => (
            ModelSpec::SaWno(SaWnoSpec {
                net: WnoSpec {
                    learned_details: wno.level.min(3),
                    ..wno
                },
                self_adaptive: SelfAdaptiveSpec { lr: 1e-3 },
            }),
            adam(3e-3, 60, 16),
        ),
        "linear" => (ModelSpec::Linear(linear(io, 50.min(nt / 8))), closed_form()),
        _ => (
            ModelSpec::Gru(GruSpec {
                io,
                hidden: 32,
                layers: 1,
            }),
            adam(1e-2, 60, 16),
        ),
    };
    Preset {
        spec,
        options,
        source: "small test preset (not from the paper)",
    }
}

/// The linear kind: the whole record causally plus `noncausal` future taps, the default ridge grid.
fn linear(io: IoSpec, noncausal: usize) -> LinearSpec {
    LinearSpec {
        causal_taps: io.nt,
        io,
        noncausal_taps: noncausal,
        ridge_grid: default_ridge_grid(),
    }
}

/// The linear kind's "budget": one closed-form fit per ridge strength (the trainer reports each as
/// an epoch).
fn closed_form() -> TrainOptions {
    opts(
        Budget::Epochs(default_ridge_grid().len()),
        1,
        LrSchedule::Constant { lr: 0.0 },
        0.0,
    )
}

/// The paper's "vary lr" with a budget in iterations.
fn vary(iterations: usize, batch: usize) -> TrainOptions {
    opts(
        Budget::Iterations(iterations),
        batch,
        LrSchedule::paper_vary_lr(),
        0.0,
    )
}

/// DeepONet-family batch size: not in the paper; the W-DeepONet code draws 1,200 records per iteration.
const DON_BATCH: usize = 1200;

fn paper(kind: &str, response: Response, case: u8, nt: usize) -> Result<Preset> {
    let ic = case >= 6;
    let io = IoSpec::new(nt, ic);
    let surge = response == Response::Surge;
    let step = |lr: f64, epochs: usize, batch: usize, wd: f64| {
        opts(
            Budget::Epochs(epochs),
            batch,
            LrSchedule::StepDecay {
                lr,
                every_epochs: 50,
                gamma: 0.5,
            },
            wd,
        )
    };
    let p = |spec, options, source| {
        Ok(Preset {
            spec,
            options,
            source,
        })
    };
    match kind {
        "deeponet" => {
            // (branch and trunk widths, iterations, source); Adam at a constant 1e-4
            let (widths, iterations, source): (&[usize], usize, &'static str) = if surge {
                (&[750; 4], 100_000, "table S6 (surge), batch from the W-DeepONet code")
            } else if response == Response::Tension {
                (&[256; 4], 400_000, "table S2 (tension: depth 4, width 256)")
            } else {
                (&[100; 3], 100_000, "table S2 (heave/pitch: depth 3, width 100)")
            };
            p(
                ModelSpec::Deeponet(don(io, widths, widths, true)),
                opts(
                    Budget::Iterations(iterations),
                    DON_BATCH,
                    LrSchedule::Constant { lr: 1e-4 },
                    0.0,
                ),
                source,
            )
        }
        "pod-deeponet" => p(
            ModelSpec::PodDeeponet(PodDeepOnetSpec {
                io,
                branch: vec![750, 750, 750, 100],
                modes: 100,
                ic_branch: vec![],
                activation: Activation::Sin,
            }),
            vary(1_000_000, DON_BATCH),
            "table S6 (surge; the paper gives no other response)",
        ),
        "deeponet-history" => {
            let (branch, trunk): (&[usize], &[usize]) = if case == 7 {
                (&[100, 100, 100, 100], &[100, 100, 100])
            } else {
                (&[100, 100, 300], &[100, 100, 300])
            };
            let net = don(io, branch, trunk, true);
            p(
                ModelSpec::DeeponetHistory(HistoryDeepOnetSpec {
                    net,
                    history: 5,
                    history_noise: 0.0,
                }),
                vary(100_000, DON_BATCH),
                if ic {
                    "table S8 (surge, varying ICs)"
                } else {
                    "table S6 (surge)"
                },
            )
        }
        "sa-deeponet" => p(
            ModelSpec::SaDeeponet(SaDeepOnetSpec {
                net: don(io, &[512; 4], &[512; 4], true),
                self_adaptive: SelfAdaptiveSpec { lr: 1e-4 },
            }),
            vary(1_000_000, DON_BATCH),
            "table S6 (surge); mask bounded as in the SA-WNO code, step ours (gradient ascent)",
        ),
        "w-deeponet" => {
            let (branch, trunk): (Vec<usize>, Vec<usize>) = match case {
                6 => (vec![128, 128, 128, 128], vec![128, 128, 128]),
                7 | 9 => (vec![128, 128, 128, 800], vec![128, 128, 800]),
                8 => (vec![128, 128, 128, 500], vec![128, 128, 500]),
                10 => (vec![256, 256, 256, 800], vec![256, 256, 800]),
                _ => (vec![128, 128, 128, 300], vec![128, 128, 300]),
            };
            p(
                ModelSpec::WDeeponet(WDeepOnetSpec {
                    net: don(io, &branch, &trunk, false),
                    wavelet: "db1".into(),
                }),
                vary(1_000_000, DON_BATCH),
                if ic {
                    "table S8 (surge, varying ICs)"
                } else {
                    "table S6 (surge); linear trunk output as in the paper's code"
                },
            )
        }
        "fno" => p(
            ModelSpec::Fno(FnoSpec {
                io,
                width: 32,
                layers: 4,
                modes: if surge {
                    (nt / 2 + 1).min(501)
                } else {
                    50.min(nt / 2 + 1)
                },
                activation: Activation::Relu,
                head_width: 128,
                padding_fraction: 0.0,
            }),
            TrainOptions {
                loss: Loss::RelL2,
                ..step(1e-3, 300, 20, 1e-4)
            },
            if surge {
                "tables S7/S9 (surge: modes 501); batch 20, StepLR(50, 0.5), wd 1e-4, relative-L2 loss from the FNO code"
            } else {
                "table S3; batch 20, StepLR(50, 0.5), wd 1e-4, relative-L2 loss from the FNO code"
            },
        ),
        "wno" => p(
            ModelSpec::Wno(WnoSpec {
                io,
                width: 64,
                layers: 4,
                level: 6,
                wavelet: "db20".into(),
                activation: Activation::Relu,
                head_width: 128,
                fine_details: FineDetails::PassThrough,
                learned_details: 1,
            }),
            TrainOptions {
                loss: Loss::RelL2,
                ..step(1e-3, 300, 20, 1e-6)
            },
            "tables S4/S7/S9; batch 20, StepLR(50, 0.5), wd 1e-6, relative-L2 loss from the WNO codes",
        ),
        "sa-wno" => p(
            ModelSpec::SaWno(SaWnoSpec {
                net: WnoSpec {
                    io,
                    width: if ic { 32 } else { 48 },
                    layers: 5,
                    level: 6,
                    wavelet: "db24".into(),
                    activation: Activation::Gelu,
                    head_width: 128,
                    fine_details: FineDetails::PassThrough,
                    learned_details: 3,
                },
                self_adaptive: SelfAdaptiveSpec { lr: 1e-4 },
            }),
            step(1e-3, 300, 50, 1e-6),
            if ic {
                "table S9 (width 32); 5 blocks learning the approximation and 3 coarsest details, batch 50, \
                 StepLR(50, 0.5), wd 1e-6, weighted-MSE loss from the SA-WNO code; mask step ours (gradient ascent)"
            } else {
                "table S7 (width 48); 5 blocks learning the approximation and 3 coarsest details, batch 50, \
                 StepLR(50, 0.5), wd 1e-6, weighted-MSE loss from the SA-WNO code; mask step ours (gradient ascent)"
            },
        ),
        "linear" => p(
            ModelSpec::Linear(linear(io, 50)),
            closed_form(),
            "not in the paper: the classical linear baseline (FIR over the record, 10 s of non-causal \
             taps at dt = 0.2 s, ridge chosen on the validation split)",
        ),
        _ => {
            // The tables' "iterations" are passes over the training set (epochs).
            let (layers, hidden, lr, epochs) = match case {
                1 | 6 => (1, 50, 1e-4, 3_000),
                2 | 7 => (2, 200, 1e-4, 3_000),
                _ => (2, 200, 1e-5, 1_000),
            };
            p(
                ModelSpec::Gru(GruSpec { io, hidden, layers }),
                opts(
                    Budget::Epochs(epochs),
                    20,
                    LrSchedule::Constant { lr },
                    0.0,
                ),
                "tables S5/S7/S9 (per case; their iterations are epochs); batch 20 not in the paper",
            )
        }
    }
}
