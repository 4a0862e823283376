//! `seakeep bench paper`: the study of Cao et al. (2023) end to end on this machine. For each case and
//! response it simulates the case's dataset (cached by request, seed and simulator sources), trains every
//! model kind with its paper preset (`paper-caseN`) for `--trials` seeds, evaluates on the held-out sea
//! state, times prediction of 1,000 records, draws figures, optionally runs the PyTorch peer on the same
//! exported data, and writes `report.md`, `results.csv` and `summary.csv` (see `report`).
//!
//! The reduced study (`make bench`) shrinks the record counts (`--scale`), the epochs and iterations
//! (`--budget-scale`) and caps each training's wall time (`--max-train-s`): an equal-time comparison,
//! not the paper's budgets. The report says which budget each run reached.

pub mod accuracy;
mod accuracy_state;
#[cfg(test)]
mod golden;
mod peers;
mod published;
mod report;

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::Context;

pub use seakeep::bench::paper::TrialRow;
use seakeep::bench::TrialResult;
use seakeep::dataset::{self, Dataset, Response};
use seakeep::jobs::trial::{train_trial, Trial};
use seakeep::operators::{self, preset, split::split_indices, Budget, Training, KINDS};
use seakeep::sea::{self, CaseRequest, SimulateRequest};

#[derive(Debug, Clone, clap::Args)]
pub struct PaperArgs {
    /// Comma-separated case numbers (1-5 zero initial conditions, 6-10 varying).
    #[arg(long, default_value = "1,2,3,8")]
    pub cases: String,
    #[arg(long, default_value = "heave,pitch,tension,surge")]
    pub responses: String,
    /// Comma-separated model kinds, or "all" (the nine kinds of the paper and linear).
    #[arg(long, default_value = "all")]
    pub models: String,
    /// Fraction of each case's records to simulate (0 < F <= 1).
    #[arg(long, default_value_t = 1.0)]
    pub scale: f64,
    /// Fraction of each preset's epochs / iterations to train (default: --scale).
    #[arg(long)]
    pub budget_scale: Option<f64>,
    /// Wall-clock cap per training in seconds (none by default).
    #[arg(long)]
    pub max_train_s: Option<f64>,
    /// As --max-train-s, in CPU seconds of this process: a cap other processes' load does not shrink.
    #[arg(long)]
    pub max_train_cpu_s: Option<f64>,
    /// At least this many validation and test records per case, whatever the scale.
    #[arg(long, default_value_t = 0)]
    pub min_eval: usize,
    #[arg(long, default_value_t = 3)]
    pub trials: usize,
    /// Base seed: of the simulated records, and trial k trains with seed + k.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Where the report, CSVs and figures go.
    #[arg(long, default_value = "bench/results/paper")]
    pub out: PathBuf,
    /// Simulated datasets are cached here (default ~/.cache/seakeep/paper-data).
    #[arg(long)]
    pub cache_dir: Option<PathBuf>,
    /// Test records drawn per case and response, prediction against truth.
    #[arg(long, default_value_t = 2)]
    pub figure_records: usize,
    /// Also train the PyTorch peer (bench/peers/paper_peer.py) on the same exported data.
    #[arg(long)]
    pub peers: bool,
    /// Python with torch for the peer (bench/peers/setup.sh makes it).
    #[arg(long, default_value = "bench/peers/.venv/bin/python")]
    pub peer_python: PathBuf,
    /// The case and response the peer comparison trains on.
    #[arg(long, default_value = "2:heave")]
    pub peer_on: String,
    #[arg(long, default_value_t = 10)]
    pub peer_fno_epochs: usize,
    #[arg(long, default_value_t = 3)]
    pub peer_gru_epochs: usize,
    /// The command line to print in the report (make bench passes its own).
    #[arg(long)]
    pub command_line: Option<String>,
}

/// One simulated case dataset.
pub struct CaseData {
    pub case: u8,
    pub response: Response,
    pub path: PathBuf,
    pub ds: Dataset,
    /// Seconds the simulator took (when it was cached: the time recorded when it was made).
    pub sim_seconds: f64,
    pub cached: bool,
    pub sizes: [usize; 3],
    pub sea_states: usize,
    /// Training records of the full-scale case (for projecting full-budget training times).
    pub full_train: usize,
    /// What a linear filter explains of the response (`operators::predictability`); the error when
    /// it could not be computed.
    pub predictability: Result<operators::Predictability, String>,
}

fn list<T>(text: &str, parse: impl Fn(&str) -> anyhow::Result<T>) -> anyhow::Result<Vec<T>> {
    text.split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(parse)
        .collect()
}

fn parse_response(r: &str) -> anyhow::Result<Response> {
    Response::parse(r).with_context(|| format!("unknown response '{r}'"))
}

/// Comma-separated case numbers, each one of 1..10.
fn parse_cases(text: &str) -> anyhow::Result<Vec<u8>> {
    list(text, |c| {
        let n: u8 = c.parse().with_context(|| format!("bad case '{c}'"))?;
        anyhow::ensure!((1..=10).contains(&n), "case {n} is not one of 1..10");
        Ok(n)
    })
}

/// Comma-separated model kinds, each one of `KINDS`.
fn parse_kinds(text: &str) -> anyhow::Result<Vec<String>> {
    list(text, |k| {
        anyhow::ensure!(
            KINDS.contains(&k),
            "unknown model kind '{k}'; expected {KINDS:?}"
        );
        Ok(k.to_string())
    })
}

pub fn run(args: PaperArgs) -> anyhow::Result<()> {
    let started = Instant::now();
    let cases = parse_cases(&args.cases)?;
    let responses = list(&args.responses, parse_response)?;
    let kinds: Vec<String> = if args.models == "all" {
        KINDS.iter().map(|k| k.to_string()).collect()
    } else {
        parse_kinds(&args.models)?
    };
    let budget_scale = args.budget_scale.unwrap_or(args.scale);
    anyhow::ensure!(
        budget_scale > 0.0 && budget_scale <= 1.0,
        "--budget-scale must be in (0, 1]"
    );
    anyhow::ensure!(args.trials >= 1, "--trials must be at least 1");
    let Setup {
        cache,
        load_before,
        pool,
    } = setup(&args.out, args.cache_dir.as_deref(), args.threads)?;

    let mut data = Vec::new();
    for &case in &cases {
        for &response in &responses {
            let d = pool.install(|| {
                case_data(
                    &cache,
                    CaseAt {
                        case,
                        response,
                        scale: args.scale,
                        min_eval: args.min_eval,
                        seed: args.seed,
                    },
                )
            })?;
            eprintln!(
                "case {case} {}: {} / {} / {} records ({} sea states), simulated in {:.1} s{}",
                response.name(),
                d.sizes[0],
                d.sizes[1],
                d.sizes[2],
                d.sea_states,
                d.sim_seconds,
                if d.cached { " (cached)" } else { "" }
            );
            data.push(d);
        }
    }

    let cancel = AtomicBool::new(false);
    let mut rows = Vec::new();
    // Prediction time depends on the network, not on the weights or the case: timed once per spec.
    let mut predict_times = std::collections::HashMap::new();
    let total = data.len() * kinds.len() * args.trials;
    for d in &data {
        let mut curves = Vec::new();
        let mut shown = Vec::new();
        for kind in &kinds {
            for trial in 0..args.trials {
                let done = rows.len();
                let (row, model) = train_one(
                    &args,
                    d,
                    kind,
                    trial,
                    budget_scale,
                    &cancel,
                    &mut predict_times,
                );
                eprintln!(
                    "[{}/{total}] case {} {} {kind} trial {trial}: {}",
                    done + 1,
                    d.case,
                    d.response.name(),
                    match &row.result.error {
                        Some(e) => format!("failed: {e}"),
                        None => format!(
                            "mse {:.3e} rel_l2 {:.3} skill {:.3} fluct_l2 {:.3} in {:.1} s ({} epochs, {} iterations{})",
                            row.result.mse,
                            row.result.rel_l2,
                            row.result.skill,
                            row.result.fluct_rel_l2,
                            row.result.train_s,
                            row.result.epochs,
                            row.result.iterations,
                            if row.capped { ", capped" } else { "" }
                        ),
                    }
                );
                if let (0, Some((model, history))) = (trial, model) {
                    curves.push((kind.clone(), history));
                    shown.push((kind.clone(), model));
                }
                rows.push(row);
            }
        }
        report::case_figures(&args.out, d, &shown, &curves, args.figure_records)?;
    }

    let peer = if args.peers {
        Some(peers::run(&args, &data, &cancel)?)
    } else {
        None
    };
    let meta = report::Meta {
        command: args
            .command_line
            .clone()
            .unwrap_or_else(|| std::env::args().collect::<Vec<_>>().join(" ")),
        args: args.clone(),
        budget_scale,
        seconds: started.elapsed().as_secs_f64(),
        load_before,
        load_after: std::fs::read_to_string("/proc/loadavg").unwrap_or_default(),
    };
    report::write(&args.out, &meta, &data, &rows, peer.as_ref())?;
    eprintln!(
        "wrote {} ({} trainings in {:.0} s)",
        args.out.join("report.md").display(),
        rows.len(),
        meta.seconds
    );
    Ok(())
}

/// What both benches set up before they simulate: the data cache, the load average before the run
/// and the thread pool of `threads` (libtorch's threads too).
struct Setup {
    cache: PathBuf,
    load_before: String,
    pool: rayon::ThreadPool,
}

fn setup(out: &Path, cache_dir: Option<&Path>, threads: usize) -> anyhow::Result<Setup> {
    let cache = cache_dir.map_or_else(default_cache, Path::to_path_buf);
    std::fs::create_dir_all(out.join("figures"))
        .with_context(|| format!("creating {}", out.display()))?;
    let load_before = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    tch::set_num_threads(threads as i32);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    Ok(Setup {
        cache,
        load_before,
        pool,
    })
}

fn default_cache() -> PathBuf {
    std::env::var_os("HOME")
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir)
        .join(".cache/seakeep/paper-data")
}

/// Which case dataset to simulate: the case, the response whose record counts it takes (they differ
/// in cases 1 and 6 only; every dataset holds all four responses), the scale and the seed.
#[derive(Debug, Clone, Copy)]
pub struct CaseAt {
    pub case: u8,
    pub response: Response,
    pub scale: f64,
    pub min_eval: usize,
    pub seed: u64,
}

/// What `case_data` simulates for `at`, and the stem of its cache files when the simulator's sources
/// digest to `source` (`build_info::SIMULATOR_SOURCE` for this build's).
fn cache_request(
    at: CaseAt,
    source: &str,
) -> anyhow::Result<(SimulateRequest, serde_json::Value, String)> {
    let CaseAt { case, response, .. } = at;
    let req = SimulateRequest {
        case: Some(CaseRequest {
            case,
            response,
            scale: at.scale,
            min_eval: at.min_eval,
        }),
        seed: at.seed,
        ..Default::default()
    };
    // the request carries the model's options; the simulator's revision and the digest of its sources keep
    // data of different simulators apart (a commit that leaves src/sea/ and the platform data alone reuses
    // the cache)
    // Keyed by what is simulated (the recipe's sea states and counts), not by the response asked for:
    // every dataset holds all four responses, so the responses of a case whose sizes agree (all of cases
    // 2-5 and 7-10, heave and pitch in cases 1 and 6) share one simulation.
    let recipe = sea::case_recipe_with(case, response, at.scale, at.min_eval)?;
    let key = serde_json::json!({
        "case": case,
        "initial": recipe.initial,
        "train": recipe.train,
        "held_out": recipe.held_out,
        "sizes": recipe.sizes,
        "seed": req.seed,
        "simulator": req.options.provenance(),
        "simulator_source": source,
    });
    let digest = dataset::summary::sha256_hex(key.to_string().as_bytes());
    let stem = format!("case{case}-{}", &digest[..12]);
    Ok((req, key, stem))
}

/// The sha256 of a dataset's records: of its arrays as an uncompressed `.npz` without attributes, so two
/// simulations that made the same numbers have the same digest whatever sources or revision made them.
pub(crate) fn records_digest(ds: &Dataset) -> anyhow::Result<String> {
    let bytes = dataset::npz_bytes(ds, dataset::Compression::Stored)?;
    Ok(dataset::summary::sha256_hex(&bytes))
}

/// `records_digest` of the dataset that a simulator with sources `source` cached for `at`, if `cache`
/// still holds it.
pub(crate) fn cached_records_digest(
    cache: &Path,
    at: CaseAt,
    source: &str,
) -> Option<anyhow::Result<String>> {
    let (.., stem) = cache_request(at, source).ok()?;
    let path = cache.join(format!("{stem}.npz"));
    path.exists().then(|| {
        let ds =
            dataset::read_path(&path).with_context(|| format!("reading {}", path.display()))?;
        records_digest(&ds)
    })
}

/// The case's dataset, from the cache when the same request was simulated by the same simulator sources.
fn case_data(cache: &Path, at: CaseAt) -> anyhow::Result<CaseData> {
    let CaseAt { case, response, .. } = at;
    let (req, key, stem) = cache_request(at, seakeep::build_info::SIMULATOR_SOURCE)?;
    let path = cache.join(format!("{stem}.npz"));
    let info = cache.join(format!("{stem}.json"));
    let (ds, sim_seconds, cached) =
        match (dataset::read_path(&path), std::fs::read_to_string(&info)) {
            (Ok(ds), Ok(text)) => {
                let v: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
                (ds, v["sim_seconds"].as_f64().unwrap_or(f64::NAN), true)
            }
            _ => {
                std::fs::create_dir_all(cache)
                    .with_context(|| format!("creating {}", cache.display()))?;
                let t = Instant::now();
                let ds = sea::generate(&req, &|_, _| {}, &AtomicBool::new(false))?;
                let secs = t.elapsed().as_secs_f64();
                let tmp = cache.join(format!("{stem}.npz.tmp"));
                let provenance = req.options.provenance().to_string();
                let bytes = dataset::npz_bytes_with_attributes(
                    &ds,
                    dataset::Compression::Stored,
                    &[(dataset::SIMULATOR_ARRAY, &provenance)],
                )?;
                dataset::atomic::write_atomic(&tmp, &bytes)?;
                std::fs::rename(&tmp, &path)?;
                dataset::atomic::write_atomic(
                    &info,
                    serde_json::json!({"sim_seconds": secs, "key": key})
                        .to_string()
                        .as_bytes(),
                )?;
                (ds, secs, false)
            }
        };
    let idx = split_indices(&ds, (0.8, 0.1), 0)?;
    let full_train = sea::case_recipe(case, response, 1.0)?.sizes.train;
    let mut states: Vec<(u64, u64)> = ds
        .hs
        .iter()
        .zip(&ds.tz)
        .map(|(h, t)| (h.to_bits(), t.to_bits()))
        .collect();
    states.sort_unstable();
    states.dedup();
    let predictability = operators::predictability(&ds, response).map_err(|e| e.to_string());
    Ok(CaseData {
        predictability,
        case,
        response,
        path,
        sizes: [idx[0].len(), idx[1].len(), idx[2].len()],
        sea_states: states.len(),
        ds,
        sim_seconds,
        cached,
        full_train,
    })
}

fn scale_budget(b: Budget, f: f64) -> Budget {
    let s = |n: usize| ((n as f64 * f).round() as usize).max(1);
    match b {
        Budget::Epochs(e) => Budget::Epochs(s(e)),
        Budget::Iterations(i) => Budget::Iterations(s(i)),
    }
}

fn budget_text(b: Budget) -> String {
    match b {
        Budget::Epochs(e) => format!("epochs {e}"),
        Budget::Iterations(i) => format!("iterations {i}"),
    }
}

type Curve = Vec<(usize, f64, f64)>;

/// Trains one trial; on success also returns the model and its (epoch, train, validation) loss curve.
fn train_one(
    args: &PaperArgs,
    d: &CaseData,
    kind: &str,
    trial: usize,
    budget_scale: f64,
    cancel: &AtomicBool,
    predict_times: &mut std::collections::HashMap<String, Option<f64>>,
) -> (TrialRow, Option<(operators::TrainedModel, Curve)>) {
    let mut row = TrialRow {
        result: TrialResult {
            case: d.case,
            response: d.response.name().to_string(),
            trial,
            seed: args.seed + trial as u64,
            ..Default::default()
        },
        kind: kind.to_string(),
        n_train: d.sizes[0],
        n_test: d.sizes[2],
        ..Default::default()
    };
    let varying = d.case >= 6;
    let p = match preset(
        kind,
        &format!("paper-case{}", d.case),
        d.response,
        d.ds.nt(),
        varying,
    ) {
        Ok(p) => p,
        Err(e) => {
            row.result.error = Some(e.to_string());
            return (row, None);
        }
    };
    let mut spec = p.spec.clone();
    // POD needs at least as many training records as modes; a scaled case may have fewer.
    if let operators::ModelSpec::PodDeeponet(s) = &mut spec {
        if s.modes > d.sizes[0] {
            row.note = Some(format!(
                "POD modes {} -> {} (training records)",
                s.modes, d.sizes[0]
            ));
            s.modes = d.sizes[0];
            // the branch's last layer gives one coefficient per mode
            if let Some(last) = s.branch.last_mut() {
                *last = s.modes;
            }
        }
    }
    let mut o = p.options.clone();
    row.paper_budget = budget_text(o.budget);
    let full_passes = match o.budget {
        Budget::Epochs(e) => (e * d.full_train) as f64,
        Budget::Iterations(i) => (i * o.batch_size.min(d.full_train)) as f64,
    };
    o.budget = scale_budget(o.budget, budget_scale);
    o.seed = row.result.seed;
    o.threads = Some(args.threads);
    o.max_seconds = args.max_train_s;
    o.max_cpu_seconds = args.max_train_cpu_s;
    let t = Instant::now();
    let plan = Training {
        dataset: &d.ds,
        responses: &[d.response],
        spec: &spec,
        options: &o,
        start: Default::default(),
    };
    let Trial {
        outcome: out,
        report,
        ..
    } = match train_trial(&plan, &mut |_| {}, cancel) {
        Ok(t) => t,
        Err(e) => {
            row.result.error = Some(e.to_string());
            row.result.train_s = t.elapsed().as_secs_f64();
            return (row, None);
        }
    };
    row.result.params = report.parameters;
    row.result.epochs = report.epochs;
    row.result.iterations = report.iterations;
    row.capped = match o.budget {
        Budget::Epochs(e) => report.epochs < e,
        Budget::Iterations(i) => report.iterations < i,
    } && o.patience.is_none();
    row.result.best_epoch = report.best_epoch;
    row.result.train_s = out.train_seconds;
    // Records passed through the network: whole epochs, plus the share of a cut-short last epoch.
    let n = d.sizes[0].max(1);
    let per_epoch = n.div_ceil(o.batch_size.min(n).max(1));
    let passes = report.iterations as f64 * n as f64 / per_epoch as f64;
    row.records_per_s = passes / out.train_seconds.max(1e-9);
    row.projected_full_s = full_passes / row.records_per_s;
    let m = &report.metrics;
    row.result.mse = m.test_mse;
    row.result.rel_l2 = m.test_rel_l2;
    row.trivial_mse = m.trivial_test_mse;
    row.result.trivial_rel_l2 = m.trivial_test_rel_l2;
    row.result.skill = m.test_skill.unwrap_or(f64::NAN);
    row.result.fluct_rel_l2 = m.test_fluct_rel_l2;
    if trial == 0 {
        let key = serde_json::to_string(out.model.spec()).unwrap_or_default();
        row.result.predict_1000_s = *predict_times
            .entry(key)
            .or_insert_with(|| predict_1000(&out.model, &d.ds, varying));
    }
    let curve = out
        .history
        .iter()
        .map(|h| (h.epoch, h.train_loss, h.val_loss))
        .collect();
    (row, Some((out.model, curve)))
}

/// Wall time of one call predicting 1,000 records (the dataset's records reused cyclically).
fn predict_1000(model: &operators::TrainedModel, ds: &Dataset, varying: bool) -> Option<f64> {
    let (n, nt) = (1000, ds.nt());
    let eta: Vec<f32> = (0..n)
        .flat_map(|i| ds.row(&ds.eta, i % ds.len()).to_vec())
        .collect();
    let ic: Vec<f32> = (0..n)
        .flat_map(|i| ds.ic[(i % ds.len()) * 6..(i % ds.len()) * 6 + 6].to_vec())
        .collect();
    let ic = varying.then_some(ic.as_slice());
    // warm-up on one record (first-call allocations)
    operators::predict(model, &eta[..nt], 1, ic.map(|c| &c[..6])).ok()?;
    let t = Instant::now();
    operators::predict(model, &eta, n, ic).ok()?;
    Some(t.elapsed().as_secs_f64())
}

/// Test-split record indices of a case dataset, in order.
pub fn test_records(ds: &Dataset) -> Vec<usize> {
    split_indices(ds, (0.8, 0.1), 0)
        .map(|i| i[2].iter().map(|&r| r as usize).collect())
        .unwrap_or_default()
}
