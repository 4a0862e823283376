//! `seakeep bench accuracy`: how accurate each kind gets under one fixed training budget, shown beside
//! its floor (the trivial predictor and the `linear` kind) and the data's predictability (what a linear
//! filter explains of the held-out records, `operators::predictability`).
//!
//! For each case (default 2 and 7 at scale 0.25, from the simulator's defaults) and response, every
//! kind trains with its `paper-caseN` preset for `--trials` seeds, with the preset's epoch or iteration
//! count lifted so that only the budget stops it: `--budget-s` seconds of wall time, or, by default,
//! `--budget-s` x `--threads` CPU seconds of this process, a budget that other processes on a shared
//! machine do not shrink. Early stopping (a preset's patience) may end a training sooner. Each
//! training reports the test relative L2, skill and tension fluctuation error, and the time at which
//! its validation relative L2 first reached 0.1 and 0.05. With `--multi`, the kinds that take the
//! multi-response form also train one network for all the responses at once under one budget. With
//! `--peers`, neuraloperator's FNO (bench/peers/accuracy_peer.py) trains on the same exported records
//! under the same budget. Output: `report.md`, `results.csv`, `summary.csv` and loss-curve figures.
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::Context;

use seakeep::dataset::Response;
use seakeep::figures::{self, Panel, Series};
use seakeep::operators::{self, preset, Budget, EpochProgress, MULTI_RESPONSE_KINDS};
use seakeep::sea;

use super::accuracy_state::{write_rows, State};
use super::{
    cached_records_digest, case_data, list, parse_cases, parse_kinds, parse_response, predict_1000,
    records_digest, setup, CaseAt, CaseData, Setup,
};
pub use seakeep::bench::accuracy::Row;
use seakeep::bench::accuracy::{multi_reading, reading, summarise, Cell, LEVELS};
use seakeep::bench::TrialResult;

/// The model column of neuraloperator's FNO.
const PEER: &str = "neuraloperator fno";

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Clock {
    /// CPU seconds of this process: `--budget-s` x `--threads`.
    Cpu,
    /// Wall-clock seconds: `--budget-s`.
    Wall,
}

#[derive(Debug, Clone, clap::Args)]
pub struct AccuracyArgs {
    #[arg(long, default_value = "2,7")]
    pub cases: String,
    #[arg(long, default_value = "heave,pitch,tension,surge")]
    pub responses: String,
    /// Kinds to train (default: the issue's, `bench::accuracy::ISSUE_KINDS`).
    #[arg(long, default_value_t = seakeep::bench::accuracy::ISSUE_KINDS.join(","))]
    pub kinds: String,
    /// Fraction of each case's records (0.25: 3,500 training records in cases 2 and 7).
    #[arg(long, default_value_t = 0.25)]
    pub scale: f64,
    #[arg(long, default_value_t = 0)]
    pub min_eval: usize,
    /// Training budget per training, seconds on `--threads` threads (see `--clock`).
    #[arg(long, default_value_t = 600.0)]
    pub budget_s: f64,
    #[arg(long, value_enum, default_value_t = Clock::Cpu)]
    pub clock: Clock,
    #[arg(long, default_value_t = 2)]
    pub trials: usize,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Arithmetic of the training steps of the kinds with a bf16 path (`operators::BF16_TRAINING_KINDS`);
    /// the others train in f32 whatever this says.
    #[arg(long, default_value = "f32")]
    pub precision: operators::Precision,
    /// Also train one multi-response network per kind that takes the form (all responses, one budget).
    #[arg(long)]
    pub multi: bool,
    /// Also train neuraloperator's FNO (bench/peers/accuracy_peer.py) under the same budget.
    #[arg(long)]
    pub peers: bool,
    /// Python with torch and neuraloperator (bench/peers/setup.sh makes it).
    #[arg(long, default_value = "bench/peers/.venv/bin/python")]
    pub peer_python: PathBuf,
    /// Records of the held-out sea state simulated twice, with two futures, to measure the ceiling
    /// (`sea::ceiling`); 0 skips it.
    #[arg(long, default_value_t = 40)]
    pub ceiling_records: usize,
    #[arg(long, default_value = "bench/results/accuracy")]
    pub out: PathBuf,
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    /// The command line to print in the report (make bench-accuracy passes its own).
    #[arg(long)]
    pub command_line: Option<String>,
    /// Carry on the run saved in `--out` (results.csv, curves.csv, run.json): the trainings it has are
    /// kept, the rest (and any that failed) are trained; refused if its settings differ from these.
    #[arg(long)]
    pub resume: bool,
    /// Train nothing: write the report of the run saved in `--out` as it stands (implies `--resume`).
    #[arg(long)]
    pub report_only: bool,
}

/// Validation relative L2 of one response against the budget's clock (trial 0, for the figures).
pub(super) type Curve = Vec<(f64, f64)>;
/// A case dataset with what a linear filter explains of each response, and the ceiling of its held-out
/// sea state (`sea::ceiling`; `None` with `--ceiling-records 0`).
pub(super) type CaseWithPredictability = (
    CaseData,
    Vec<(Response, Result<operators::Predictability, String>)>,
    Option<Result<sea::ceiling::Ceiling, String>>,
);
pub fn run(args: AccuracyArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let cases = parse_cases(&args.cases)?;
    let responses = list(&args.responses, parse_response)?;
    let kinds = parse_kinds(&args.kinds)?;
    anyhow::ensure!(
        args.budget_s.is_finite() && args.budget_s > 0.0,
        "--budget-s must be a positive number of seconds"
    );
    anyhow::ensure!(args.trials >= 1, "--trials must be at least 1");
    anyhow::ensure!(args.threads >= 1, "--threads must be at least 1");
    if args.clock == Clock::Cpu {
        anyhow::ensure!(
            operators::process_cpu_seconds().is_some(),
            "this system does not expose the process's CPU time (/proc/self/stat): use --clock wall"
        );
    }
    let Setup {
        cache,
        load_before,
        pool,
    } = setup(&args.out, args.cache_dir.as_deref(), args.threads)?;

    let cancel = AtomicBool::new(false);
    let mut state = State::start(&args)?;
    let earlier = state.run.runs - usize::from(!args.report_only);
    if earlier > 0 {
        eprintln!(
            "{} {}: {} rows kept from {earlier} earlier run(s)",
            if args.report_only {
                "reporting"
            } else {
                "resuming"
            },
            args.out.display(),
            state.rows.len(),
        );
    }
    let mut data = Vec::new();
    // Saves everything so far, so that an interrupted run keeps what it measured.
    // (`--report-only` changes nothing saved.)
    let save = |state: &State| match args.report_only {
        true => Ok(()),
        false => state.save(&args.out, started.elapsed().as_secs_f64()),
    };
    for &case in &cases {
        // Every case dataset holds all four responses; its record counts are heave's (the same for
        // all responses outside cases 1 and 6).
        let at = CaseAt {
            case,
            response: responses[0],
            scale: args.scale,
            min_eval: args.min_eval,
            seed: args.seed,
        };
        let d = pool.install(|| case_data(&cache, at))?;
        state.check_records(case, &records_digest(&d.ds)?, |source| {
            cached_records_digest(&cache, at, source)
        })?;
        eprintln!(
            "case {case}: {} / {} / {} records ({} sea states), simulated in {:.1} s{}",
            d.sizes[0],
            d.sizes[1],
            d.sizes[2],
            d.sea_states,
            d.sim_seconds,
            if d.cached { " (cached)" } else { "" }
        );
        let predictability: Vec<_> = responses
            .iter()
            .map(|&r| {
                (
                    r,
                    operators::predictability(&d.ds, r).map_err(|e| e.to_string()),
                )
            })
            .collect();
        let ceiling = (args.ceiling_records > 0).then(|| {
            if let Some(c) = state.run.ceilings.get(&case) {
                return c.clone();
            }
            let t = Instant::now();
            let c = pool
                .install(|| case_ceiling(case, responses[0], &args))
                .map_err(|e| e.to_string());
            match &c {
                Ok(c) => eprintln!(
                    "case {case}: ceiling of Hs {} m / Tz {} s from {} record pairs in {:.1} s: {}",
                    c.hs_m,
                    c.tz_s,
                    c.records,
                    t.elapsed().as_secs_f64(),
                    c.responses
                        .iter()
                        .map(|r| format!(
                            "{} skill <= {:.4}, rel L2 >= {:.4}",
                            r.response.name(),
                            r.skill_ceiling,
                            r.min_rel_l2
                        ))
                        .collect::<Vec<_>>()
                        .join("; ")
                ),
                Err(e) => eprintln!("case {case}: no ceiling: {e}"),
            }
            state.run.ceilings.insert(case, c.clone());
            c
        });
        save(&state)?;
        let names: Vec<&str> = responses.iter().map(|r| r.name()).collect();
        for &response in &responses {
            for kind in &kinds {
                for trial in 0..args.trials {
                    if args.report_only || state.done(case, kind, trial, &[response.name()]) {
                        continue;
                    }
                    let (row, curve) = train_cell(&args, &d, &[response], kind, trial, &cancel);
                    log_rows(&row);
                    state.keep(case, kind, trial, &[response], row, curve);
                    save(&state)?;
                }
            }
        }
        if args.multi && responses.len() > 1 {
            for kind in kinds
                .iter()
                .filter(|k| MULTI_RESPONSE_KINDS.contains(&k.as_str()))
            {
                let model = format!("{kind} (multi)");
                for trial in 0..args.trials {
                    if args.report_only || state.done(case, &model, trial, &names) {
                        continue;
                    }
                    let (row, curve) = train_cell(&args, &d, &responses, kind, trial, &cancel);
                    log_rows(&row);
                    state.keep(case, &model, trial, &responses, row, curve);
                    save(&state)?;
                }
            }
        }
        if args.peers {
            for &response in &responses {
                for trial in 0..args.trials {
                    if args.report_only || state.done(case, PEER, trial, &[response.name()]) {
                        continue;
                    }
                    let (row, curve) = peer(&args, &d, response, trial);
                    log_rows(std::slice::from_ref(&row));
                    let curve = curve.into_iter().collect();
                    state.keep(case, PEER, trial, &[response], vec![row], curve);
                    save(&state)?;
                }
            }
        }
        data.push((d, predictability, ceiling));
    }
    let revision = state.measured_by();
    let State {
        run, rows, curves, ..
    } = state;
    write_figures(&args, &curves)?;
    let meta = Meta {
        command: args
            .command_line
            .clone()
            .unwrap_or_else(|| std::env::args().collect::<Vec<_>>().join(" ")),
        revision,
        seconds: run.seconds
            + match args.report_only {
                true => 0.0,
                false => started.elapsed().as_secs_f64(),
            },
        resumed: (run.runs > 1).then(|| {
            format!(
                "over {} runs, each resuming the last (`--resume`); revisions {}; simulator sources {}, \
                 on the same records (sha256 {})",
                run.runs,
                run.revisions.join(", "),
                run.simulator_sources.join(", "),
                run.records
                    .iter()
                    .map(|(case, d)| format!("case {case} {}", &d[..16.min(d.len())]))
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }),
        load_before,
        load_after: std::fs::read_to_string("/proc/loadavg").unwrap_or_default(),
    };
    write_outputs(&args, &meta, &data, &rows, &curves)?;
    eprintln!(
        "wrote {} ({} rows in {:.0} s)",
        args.out.join("report.md").display(),
        rows.len(),
        meta.seconds
    );
    Ok(())
}

fn log_rows(rows: &[Row]) {
    for r in rows {
        eprintln!(
            "case {} {} {} trial {}: {}",
            r.result.case,
            r.result.response,
            r.model,
            r.result.trial,
            match &r.result.error {
                Some(e) => format!("failed: {e}"),
                None => format!(
                    "rel_l2 {:.4} skill {:.4} fluct_l2 {:.4} ({} epochs, {:.0} s wall, {:.0} s CPU)",
                    r.result.rel_l2, r.result.skill, r.result.fluct_rel_l2, r.result.epochs, r.result.train_s, r.cpu_s
                ),
            }
        );
    }
}

/// The budget's clock at the end of an epoch.
fn clock_of(args: &AccuracyArgs, p: &EpochProgress) -> f64 {
    match args.clock {
        Clock::Wall => p.seconds,
        Clock::Cpu => p.cpu_seconds.unwrap_or(f64::NAN),
    }
}

/// The validation error a response is judged by: relative L2, or for tension that of its fluctuation
/// (the pretension alone keeps tension's plain relative L2 below 0.05).
fn val_score(p: &EpochProgress, response: Response, i: usize) -> Option<f64> {
    if response == Response::Tension {
        p.val_fluct_rel_l2.get(i).copied()
    } else {
        p.val_rel_l2.get(i).copied()
    }
}

/// Seconds of the budget's clock at which the validation error of response `i` first reached `level`.
fn reach(
    args: &AccuracyArgs,
    history: &[EpochProgress],
    response: Response,
    i: usize,
    level: f64,
) -> Option<f64> {
    history
        .iter()
        .find(|p| val_score(p, response, i).is_some_and(|v| v <= level))
        .map(|p| clock_of(args, p))
}

/// Trains `kind` for `responses` (one network; several responses = the multi-response form) and
/// returns one row per response and the validation curves.
fn train_cell(
    args: &AccuracyArgs,
    d: &CaseData,
    responses: &[Response],
    kind: &str,
    trial: usize,
    cancel: &AtomicBool,
) -> (Vec<Row>, Vec<Curve>) {
    let multi = responses.len() > 1;
    let seed = args.seed + trial as u64;
    let base = |response: Response| TrialResult {
        case: d.case,
        response: response.name().to_string(),
        trial,
        seed,
        ..Default::default()
    };
    let model = if multi {
        format!("{kind} (multi)")
    } else {
        kind.to_string()
    };
    let failed = |e: String| -> (Vec<Row>, Vec<Curve>) {
        let rows = responses
            .iter()
            .map(|&r| Row {
                result: TrialResult {
                    error: Some(e.clone()),
                    ..base(r)
                },
                model: model.clone(),
                ..Default::default()
            })
            .collect();
        (rows, vec![])
    };
    let varying = d.case >= 6;
    let p = match preset(
        kind,
        &format!("paper-case{}", d.case),
        responses[0],
        d.ds.nt(),
        varying,
    ) {
        Ok(p) => p,
        Err(e) => return failed(e.to_string()),
    };
    let mut spec = p.spec.clone();
    spec.io_mut().outputs = responses.len();
    let mut o = p.options.clone();
    // Only the budget (or the preset's early stopping) ends the training.
    o.budget = match o.budget {
        Budget::Epochs(_) => Budget::Epochs(usize::MAX / 2),
        Budget::Iterations(_) => Budget::Iterations(usize::MAX / 2),
    };
    o.seed = seed;
    o.threads = Some(args.threads);
    if operators::check_training_precision(kind, args.precision).is_ok() {
        o.precision = args.precision;
    }
    match args.clock {
        Clock::Wall => o.max_seconds = Some(args.budget_s),
        Clock::Cpu => o.max_cpu_seconds = Some(args.budget_s * args.threads as f64),
    }
    let mut out =
        match operators::Training::new(&d.ds, responses, &spec, &o).run(&mut |_| {}, cancel) {
            Ok(out) => out,
            Err(e) => return failed(e.to_string()),
        };
    // Timed as the server predicts: with the inference form built (the weights are final here).
    out.model.prepare_for_inference();
    let predict_1000_s = (trial == 0)
        .then(|| predict_1000(&out.model, &d.ds, varying))
        .flatten();
    let rows = out
        .per_response
        .iter()
        .enumerate()
        .map(|(i, m)| Row {
            result: TrialResult {
                params: out.model.parameters(),
                epochs: out.epochs,
                iterations: out.iterations,
                best_epoch: out.best_epoch,
                train_s: out.train_seconds,
                rel_l2: m.test.rel_l2,
                skill: m.skill(),
                fluct_rel_l2: m.test.fluct_rel_l2,
                mse: m.test.mse,
                trivial_rel_l2: m.trivial_test.rel_l2,
                predict_1000_s,
                ..base(m.response)
            },
            model: model.clone(),
            cpu_s: out.cpu_seconds.unwrap_or(f64::NAN),
            reach_0_1_s: reach(args, &out.history, m.response, i, LEVELS[0]),
            reach_0_05_s: reach(args, &out.history, m.response, i, LEVELS[1]),
        })
        .collect();
    let curves = responses
        .iter()
        .enumerate()
        .map(|(i, &r)| {
            out.history
                .iter()
                .filter_map(|p| Some((clock_of(args, p), val_score(p, r, i)?)))
                .collect()
        })
        .collect();
    (rows, curves)
}

/// neuraloperator's FNO on the same exported records under the same budget.
fn peer(
    args: &AccuracyArgs,
    d: &CaseData,
    response: Response,
    trial: usize,
) -> (Row, Option<Curve>) {
    let mut row = Row {
        result: TrialResult {
            case: d.case,
            response: response.name().to_string(),
            trial,
            seed: args.seed + trial as u64,
            ..Default::default()
        },
        model: PEER.into(),
        ..Default::default()
    };
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("bench/peers/accuracy_peer.py");
    let (clock, budget) = match args.clock {
        Clock::Wall => ("wall", args.budget_s),
        Clock::Cpu => ("cpu", args.budget_s * args.threads as f64),
    };
    let out = Command::new(&args.peer_python)
        .arg(&script)
        .arg(&d.path)
        .args(["--response", response.name(), "--case", &d.case.to_string()])
        .args(["--budget-s", &budget.to_string(), "--clock", clock])
        .args(["--threads", &args.threads.to_string()])
        .args(["--seed", &row.result.seed.to_string()])
        .output();
    let v: serde_json::Value = match out {
        Err(e) => {
            row.result.error = Some(format!("{}: {e}", args.peer_python.display()));
            return (row, None);
        }
        Ok(o) if !o.status.success() => {
            let err = String::from_utf8_lossy(&o.stderr);
            row.result.error = Some(err.lines().last().unwrap_or("failed").to_string());
            return (row, None);
        }
        Ok(o) => match String::from_utf8_lossy(&o.stdout)
            .lines()
            .last()
            .map(serde_json::from_str)
        {
            Some(Ok(v)) => v,
            _ => {
                row.result.error = Some("the peer printed no JSON line".into());
                return (row, None);
            }
        },
    };
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let u = |k: &str| v[k].as_u64().unwrap_or(0) as usize;
    row.result.params = v["params"].as_i64().unwrap_or(0);
    row.result.epochs = u("epochs");
    row.result.iterations = u("iterations");
    row.result.best_epoch = u("best_epoch");
    row.result.train_s = f("train_s");
    row.cpu_s = f("cpu_s");
    row.result.rel_l2 = f("test_rel_l2");
    row.result.mse = f("test_mse");
    row.result.trivial_rel_l2 = f("trivial_rel_l2");
    row.result.skill = operators::skill(row.result.mse, f("trivial_mse"));
    row.result.fluct_rel_l2 = f("test_fluct_rel_l2");
    let curve: Curve = v["curve"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|p| Some((p[0].as_f64()?, p[1].as_f64()?)))
                .collect()
        })
        .unwrap_or_default();
    let at = |level: f64| curve.iter().find(|(_, v)| *v <= level).map(|(t, _)| *t);
    row.reach_0_1_s = at(LEVELS[0]);
    row.reach_0_05_s = at(LEVELS[1]);
    (row, Some(curve))
}

/// The ceiling of a case's held-out sea state, on the simulator the case data came from.
fn case_ceiling(
    case: u8,
    response: Response,
    args: &AccuracyArgs,
) -> anyhow::Result<sea::ceiling::Ceiling> {
    let recipe = sea::case_recipe_with(case, response, args.scale, args.min_eval)?;
    let held = recipe
        .held_out
        .first()
        .context("the case has no held-out sea state")?;
    let options = sea::SimOptions::default();
    let sim = sea::Simulator::new(sea::HydroDatabase::mss_semisub()?, options.to_config()?)?;
    Ok(sea::ceiling::ceiling(
        &sim,
        held.hs,
        held.tz,
        args.ceiling_records,
        args.seed,
        recipe.initial,
        &sea::SpectrumOptions::default(),
    )?)
}

/// `results.csv`, `summary.csv` and `report.md`.
pub(super) fn write_outputs(
    args: &AccuracyArgs,
    meta: &Meta,
    data: &[CaseWithPredictability],
    rows: &[Row],
    curves: &BTreeMap<(u8, String), Vec<(String, Curve)>>,
) -> anyhow::Result<()> {
    write_rows(&args.out.join("results.csv"), rows)?;
    let summary = summarise(rows);
    write_summary_csv(&args.out.join("summary.csv"), &summary)?;
    let report = report(args, meta, data, &summary, curves);
    std::fs::write(args.out.join("report.md"), report)?;
    Ok(())
}

fn write_summary_csv(path: &Path, cells: &[Cell]) -> anyhow::Result<()> {
    let mut s = String::from(
        "case,response,model,trials,failed,rel_l2_mean,rel_l2_std,skill_mean,fluct_rel_l2_mean,reach_0_1_s_median,reach_0_1_trials,reach_0_05_s_median,reach_0_05_trials,epochs_mean,cpu_s_mean,params,predict_1000_s\n",
    );
    let m = |v: Option<(f64, f64)>, i: usize| {
        v.map(|x| format!("{:.6}", if i == 0 { x.0 } else { x.1 }))
            .unwrap_or_default()
    };
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.3}")).unwrap_or_default();
    for c in cells {
        writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{:.1},{:.1},{},{}",
            c.case,
            c.response,
            c.model,
            c.trials,
            c.failed,
            m(c.rel_l2, 0),
            m(c.rel_l2, 1),
            m(c.skill, 0),
            m(c.fluct_rel_l2, 0),
            opt(c.reach[0].0),
            c.reach[0].1,
            opt(c.reach[1].0),
            c.reach[1].1,
            c.epochs,
            c.cpu_s,
            c.params,
            opt(c.predict_1000_s)
        )?;
    }
    std::fs::write(path, s).with_context(|| format!("writing {}", path.display()))
}

fn figure_name(case: u8, response: &str) -> String {
    format!("case{case}-{response}-validation.svg")
}

fn write_figures(
    args: &AccuracyArgs,
    curves: &BTreeMap<(u8, String), Vec<(String, Curve)>>,
) -> anyhow::Result<()> {
    let clock = match args.clock {
        Clock::Cpu => "CPU seconds",
        Clock::Wall => "seconds",
    };
    for ((case, response), series) in curves {
        let panel = Panel {
            title: format!(
                "Case {case}, {response}: validation {} while training, trial 0",
                if response == "tension" {
                    "fluctuation relative L2"
                } else {
                    "relative L2"
                }
            ),
            x_label: clock.to_string(),
            y_label: "relative L2".into(),
            series: series
                .iter()
                .enumerate()
                .map(|(k, (name, c))| {
                    let s = Series::new(
                        name.clone(),
                        c.iter().map(|p| p.0).collect(),
                        c.iter().map(|p| p.1).collect(),
                    )
                    .color(figures::PALETTE[k % figures::PALETTE.len()]);
                    if name.contains("multi") || name.contains("neuraloperator") {
                        s.dashed()
                    } else {
                        s
                    }
                })
                .collect(),
            log_y: true,
        };
        std::fs::write(
            args.out.join("figures").join(figure_name(*case, response)),
            figures::svg(&[panel], 1100.0, 420.0),
        )?;
    }
    Ok(())
}

pub(super) struct Meta {
    pub command: String,
    /// The revision of the build that measured the rows (the last, for a resumed run): a report written
    /// later from the saved run (`--report-only`) names it, not its own.
    pub revision: String,
    pub seconds: f64,
    /// How the rows came from several runs (`--resume`), if they did.
    pub resumed: Option<String>,
    pub load_before: String,
    pub load_after: String,
}

fn report(
    args: &AccuracyArgs,
    meta: &Meta,
    data: &[CaseWithPredictability],
    cells: &[Cell],
    curves: &BTreeMap<(u8, String), Vec<(String, Curve)>>,
) -> String {
    let mut s = header(args, meta);
    for (d, pred, ceiling) in data {
        floor_and_ceiling(&mut s, d, pred, ceiling);
        for (r, p) in pred {
            response_section(&mut s, d, *r, p, ceiling, cells, curves);
        }
    }
    s.push_str(&multi_reading(cells));
    s
}

/// "1 thread", "2 threads".
fn threads(n: usize) -> String {
    match n {
        1 => "1 thread".into(),
        n => format!("{n} threads"),
    }
}

/// The run's command, budget and clock, and how to read the tables.
fn header(args: &AccuracyArgs, meta: &Meta) -> String {
    let mut s = String::new();
    let (clock, budget) = match args.clock {
        Clock::Cpu => (
            "CPU seconds of the process",
            format!(
                "{:.0} CPU s ({:.0} s on {})",
                args.budget_s * args.threads as f64,
                args.budget_s,
                threads(args.threads)
            ),
        ),
        Clock::Wall => ("wall-clock seconds", format!("{:.0} s", args.budget_s)),
    };
    let _ = writeln!(s, "# Accuracy at a fixed training budget\n");
    let _ = writeln!(
        s,
        "`{}` ({}, revision {}), {:.0} s in all{}. Budget per training: {budget}, counted in {clock}; \
         {} trial(s) per cell (fewer where the \"reach\" columns count fewer; mean ± standard deviation \
         where a cell has more than one); {} libtorch thread{}{}. {}.\n",
        meta.command,
        seakeep::build_info::VERSION,
        meta.revision,
        meta.seconds,
        meta.resumed
            .as_ref()
            .map(|r| match args.report_only {
                true => format!(" ({r})"),
                false => format!(" ({r}; the load averages are the last run's)"),
            })
            .unwrap_or_default(),
        args.trials,
        args.threads,
        if args.threads == 1 { "" } else { "s" },
        match args.precision {
            operators::Precision::F32 => String::new(),
            p => format!(
                "; {} trained in {p} mixed precision (`--precision`), the other kinds in f32",
                operators::BF16_TRAINING_KINDS.join(", ")
            ),
        },
        if args.report_only {
            format!(
                "Written from the saved run (`--report-only`), load average then: {}",
                meta.load_after.trim()
            )
        } else {
            format!(
                "Load average before: {}; after: {}",
                meta.load_before.trim(),
                meta.load_after.trim()
            )
        }
    );
    let _ = writeln!(
        s,
        "Every kind trains with its `paper-caseN` preset, its epoch or iteration count lifted so that \
         only the budget (or the preset's early stopping) ends it; the weights of the best validation \
         epoch are tested on the held-out sea state. **Floor**: the trivial predictor (the training \
         records' mean response at each time step) and `linear` (a ridge least-squares FIR of the \
         whole record, fitted in closed form), and the share of the held-out variance that filter explains \
         (`operators::predictability`). **Ceiling**: what no model of the record can predict, measured \
         on the held-out sea state by simulating each of its records twice, the waves after the record \
         redrawn given the record (`sea::ceiling`: the excitation reaches a few seconds into the \
         future; a varying-IC record also depends on a history its `ic` carries only in part, which \
         this does not redraw, so there the ceiling is an upper bound). \"best possible\" is the \
         relative L2 (tension: fluctuation) of the best predictor given the record. Skill = 1 - MSE / MSE of the trivial predictor. Tension is also \
         scored by the relative L2 of its fluctuation about each record's mean, since the 1,000 kN \
         pretension makes its plain relative L2 small whatever the model. \"reach\" is the median \
         time ({clock}) at which the validation relative L2 (tension: fluctuation relative L2) first fell to 0.1 / 0.05, over the trials \
         that got there (their count in brackets).\n"
    );
    s
}

/// A case's heading and its floor-and-ceiling table (per response: what a linear filter explains,
/// the filter's and the trivial predictor's error, the ceiling).
fn floor_and_ceiling(
    s: &mut String,
    d: &CaseData,
    pred: &[(Response, Result<operators::Predictability, String>)],
    ceiling: &Option<Result<sea::ceiling::Ceiling, String>>,
) {
    let _ = writeln!(
        s,
        "## Case {}: {} / {} / {} records, {} sea states{}\n",
        d.case,
        d.sizes[0],
        d.sizes[1],
        d.sizes[2],
        d.sea_states,
        if d.case >= 6 {
            ", varying initial conditions"
        } else {
            ", zero initial conditions"
        }
    );
    let _ = writeln!(
        s,
        "| response | variance a linear filter explains | linear filter rel. L2 | trivial rel. L2 | skill ceiling | best possible rel. L2 |\n|---|---|---|---|---|---|"
    );
    let ceiling_of = |r: &Response| match ceiling {
        Some(Ok(c)) => c.responses.iter().find(|x| x.response == *r).map(|x| {
            let best = if *r == Response::Tension {
                format!("{:.4} (fluct.)", x.min_fluct_rel_l2)
            } else {
                format!("{:.4}", x.min_rel_l2)
            };
            (format!("{:.4}", x.skill_ceiling), best)
        }),
        _ => None,
    };
    for (r, p) in pred {
        let (ceil, best) = ceiling_of(r).unwrap_or_else(|| ("-".into(), "-".into()));
        match p {
            Ok(p) => {
                let _ = writeln!(
                    s,
                    "| {} | {:.4} | {:.4} | {:.4} | {ceil} | {best} |",
                    r.name(),
                    p.explained_variance,
                    p.linear_rel_l2,
                    p.trivial_rel_l2
                );
            }
            Err(e) => {
                let _ = writeln!(
                    s,
                    "| {} | not computed: {e} | | | {ceil} | {best} |",
                    r.name()
                );
            }
        }
    }
    s.push('\n');
    match ceiling {
        Some(Ok(c)) => {
            let _ = writeln!(
                s,
                "Ceiling from {} records of the held-out sea state (Hs {} m, Tz {} s), each simulated \
                 twice; eta within the record changed by at most {:.1e} of its norm between the two.\n",
                c.records, c.hs_m, c.tz_s, c.eta_change
            );
        }
        Some(Err(e)) => {
            let _ = writeln!(s, "No ceiling: {e}.\n");
        }
        None => {}
    }
}

/// One response of a case: every model's row, the reading against floor and ceiling, the figure.
fn response_section(
    s: &mut String,
    d: &CaseData,
    r: Response,
    p: &Result<operators::Predictability, String>,
    ceiling: &Option<Result<sea::ceiling::Ceiling, String>>,
    cells: &[Cell],
    curves: &BTreeMap<(u8, String), Vec<(String, Curve)>>,
) {
    let here: Vec<&Cell> = cells
        .iter()
        .filter(|c| c.case == d.case && c.response == r.name())
        .collect();
    if here.is_empty() {
        return;
    }
    let _ = writeln!(s, "### Case {}, {}\n", d.case, r.name());
    let _ = writeln!(
        s,
        "| model | params | test rel. L2 | skill | fluct. rel. L2 | reach 0.1 | reach 0.05 | epochs | CPU s | predict 1,000 |\n|---|---|---|---|---|---|---|---|---|---|"
    );
    // mean ± standard deviation over a cell's trials; a cell of one trial (a run resumed with more
    // trials for some kinds only) shows its value alone.
    let pm = |v: Option<(f64, f64)>, trials: usize| match v {
        Some((m, sd)) if sd.is_finite() && trials > 1 => format!("{m:.4} ± {sd:.4}"),
        Some((m, _)) => format!("{m:.4}"),
        None => "-".into(),
    };
    let reach = |(t, n): (Option<f64>, usize), trials: usize| match t {
        Some(t) => format!("{t:.0} s ({n}/{trials})"),
        None => "never".into(),
    };
    for c in &here {
        if let (Some(e), true) = (&c.error, c.failed == c.trials) {
            let _ = writeln!(s, "| {} | | failed: {e} | | | | | | | |", c.model);
            continue;
        }
        let ok = c.trials - c.failed;
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {:.0} | {:.0} | {} |",
            c.model,
            c.params,
            pm(c.rel_l2, ok),
            pm(c.skill, ok),
            pm(c.fluct_rel_l2, ok),
            reach(c.reach[0], ok),
            reach(c.reach[1], ok),
            c.epochs,
            c.cpu_s,
            c.predict_1000_s
                .map(|t| format!("{t:.2} s"))
                .unwrap_or_else(|| "-".into())
        );
    }
    s.push('\n');
    let best_possible = match ceiling {
        Some(Ok(c)) => c.responses.iter().find(|x| x.response == r).map(|x| {
            if r == Response::Tension {
                x.min_fluct_rel_l2
            } else {
                x.min_rel_l2
            }
        }),
        _ => None,
    };
    s.push_str(&reading(
        d.case,
        r.name(),
        p.as_ref().ok(),
        best_possible,
        &here,
    ));
    if curves.contains_key(&(d.case, r.name().to_string())) {
        let _ = writeln!(
            s,
            "![validation curves](figures/{})\n",
            figure_name(d.case, r.name())
        );
    }
}
