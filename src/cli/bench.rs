//! `seakeep bench`: the speed figures of the README, measured on this machine.
//! - `seakeep bench simulate [--records N] [--threads T]`: records per second of the simulator for 200 s
//!   zero-IC and 600 s varying-IC records (medians of 3 runs), and the cost of one record's parts.
//! - `seakeep bench operators [--kinds fno,gru,...] [--threads T]`: per kind, with the paper presets on
//!   1,000-point records, training records per second at the preset's batch size and the wall time to
//!   predict 1,000 records (medians of 3 epochs after the first and of 3 predictions: the machine is
//!   shared). `<kind>-bf16` (fno-bf16, deeponet-bf16, pod-deeponet-bf16) is that
//!   kind's paper preset training in bfloat16 mixed precision (`TrainOptions::precision`) and
//!   predicting with `Precision::Bf16` (which only the FNO has; the others predict in f32).
//! - `seakeep bench paper [--cases ..] [--scale F] ...`: the paper's study with a report (`cli/paper`).

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use seakeep::dataset::Response;
use seakeep::operators::synthetic::{driven_oscillator, OscillatorConfig};
use seakeep::operators::{self, predict, preset, train, Budget, Precision, KINDS};
use seakeep::sea::*;

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    pub what: Bench,
}

#[derive(Debug, clap::Subcommand)]
pub enum Bench {
    /// Simulator throughput.
    Simulate {
        #[arg(long, default_value_t = 1000)]
        records: usize,
        #[arg(long, default_value_t = 2)]
        threads: usize,
    },
    /// Training and prediction speed of each model kind's paper preset.
    Operators {
        /// Comma-separated kinds (default: all nine, plus gru-case2 and fno-surge).
        #[arg(long)]
        kinds: Option<String>,
        #[arg(long, default_value_t = 2)]
        threads: usize,
        /// Predict with each operation on all the threads (libtorch's intra-op parallelism, as a plain
        /// PyTorch loop does) instead of splitting the records across them (the default). Training
        /// always runs the intra-op way.
        #[arg(long)]
        intra_op: bool,
    },
    /// The paper's study: every kind on the paper's cases, accuracy, time, figures and a report.
    Paper(Box<super::paper::PaperArgs>),
    /// Accuracy at a fixed training budget: every kind against the linear floor and the data's
    /// predictability, time to accuracy, multi-response networks, the neuraloperator peer.
    Accuracy(Box<super::paper::accuracy::AccuracyArgs>),
}

pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    match args.what {
        Bench::Simulate { records, threads } => simulate(records, threads),
        Bench::Operators {
            kinds,
            threads,
            intra_op,
        } => {
            operators::set_split_records(!intra_op);
            self::operators(kinds, threads as i32);
            Ok(())
        }
        Bench::Paper(args) => super::paper::run(*args),
        Bench::Accuracy(args) => super::paper::accuracy::run(*args),
    }
}

pub use seakeep::bench::median;

fn simulate(n: usize, threads: usize) -> anyhow::Result<()> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    let cancel = AtomicBool::new(false);
    // both mooring models, side by side in one run
    for model in [MooringModel::Dynamic, MooringModel::QuasiStatic] {
        let options = SimOptions {
            mooring: model,
            ..SimOptions::default()
        };
        let t0 = Instant::now();
        let sim = Simulator::new(HydroDatabase::mss_semisub()?, options.to_config()?)?;
        let line = sim
            .mooring
            .as_ref()
            .and_then(|m| m.line_step())
            .map(|(h, k)| format!(", line step {:.4} s ({k} per platform step)", h))
            .unwrap_or_default();
        println!(
            "[{} mooring] simulator build (parse WAMIT, kernel, mooring table, lines at rest{line}): {:.1} ms",
            model.name(),
            t0.elapsed().as_secs_f64() * 1e3
        );
        // split of one record's cost
        let sea = SeaState::from_hs_tz(5.5, 9.5, &SpectrumOptions::default())?;
        let comps = sim.components(&sea, 1);
        let t = Instant::now();
        let reps = 20;
        for _ in 0..reps {
            let built = sim.built_up_components(&comps, 200.0);
            std::hint::black_box(sim.wave_forcing(&built, 4000));
        }
        println!(
            "[{} mooring] build-up + wave + force synthesis (FFTs): {:.2} ms/record",
            model.name(),
            t.elapsed().as_secs_f64() * 1e3 / reps as f64
        );
        for (label, initial, count) in [
            ("zero-IC 200 s", InitialConditions::Zero, n),
            (
                "varying-IC 1,200 s",
                InitialConditions::Varying,
                (n / 6).max(1),
            ),
        ] {
            let req = SimulateRequest {
                sea_states: vec![SeaStateCount {
                    hs: 5.5,
                    tz: 9.5,
                    count,
                }],
                initial: Some(initial),
                seed: 42,
                options: options.clone(),
                ..SimulateRequest::default()
            };
            let mut times = Vec::new();
            for _ in 0..3 {
                let t = Instant::now();
                let ds = pool.install(|| generate_with(&sim, &req, &|_, _| {}, &cancel))?;
                times.push(t.elapsed().as_secs_f64());
                assert_eq!(ds.len(), count);
            }
            let med = median(times);
            println!(
                "[{} mooring] {label}: {count} records on {threads} threads in {med:.2} s (median of 3) = {:.0} records/s",
                model.name(),
                count as f64 / med
            );
        }
    }
    Ok(())
}

fn operators(kinds: Option<String>, threads: i32) {
    tch::set_num_threads(threads);
    let nt = 1000;
    let kinds: Vec<String> = kinds
        .map(|k| k.split(',').map(str::to_string).collect())
        .unwrap_or_else(|| {
            KINDS
                .iter()
                .map(|k| k.to_string())
                .chain(["gru-case2".into(), "fno-surge".into()])
                .collect()
        });
    let mut pool = driven_oscillator(&OscillatorConfig {
        records: 1300,
        nt,
        dt_s: 0.2,
        omega_rad_s: 0.6,
        ..Default::default()
    });
    // The FNO surge preset (modes 501) trains on the same records labelled as surge.
    let heave = pool.responses[&Response::Heave].clone();
    pool.responses.insert(Response::Surge, heave);
    let mode = if operators::split_records() {
        "predictions split records across threads"
    } else {
        "intra-op threads throughout"
    };
    println!("threads={threads} ({mode}) nt={nt} CPU");
    println!(
        "{:<18} {:>10} {:>8} {:>14} {:>16}",
        "kind", "params", "batch", "train rec/s", "predict 1000 s"
    );
    // Warm-up (libtorch's lazy initialisation, first allocations) outside the timed runs.
    if let Ok(p) = preset("fno", "small", Response::Heave, nt, false) {
        let mut o = p.options.clone();
        o.budget = Budget::Iterations(2);
        let mut ds = pool.clone();
        ds.split = Some(
            (0..pool.len())
                .map(|i| {
                    if i < 40 {
                        0
                    } else if i < 44 {
                        1
                    } else {
                        2
                    }
                })
                .collect(),
        );
        let _ = train(
            &ds,
            Response::Heave,
            &p.spec,
            &o,
            &mut |_| {},
            &AtomicBool::new(false),
        );
    }
    for label in kinds {
        // "<kind>-bf16": that kind training in bf16 mixed precision and predicting in bf16.
        let bf16 = label.strip_suffix("-bf16");
        let (kind, name, response) = match label.as_str() {
            "gru-case2" => ("gru", "paper-case2", Response::Heave),
            "fno-surge" => ("fno", "paper", Response::Surge),
            k => (bf16.unwrap_or(k), "paper", Response::Heave),
        };
        let p = match preset(kind, name, response, nt, false) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("{label}: {e}");
                continue;
            }
        };
        let batch = p.options.batch_size;
        // Enough batches for a stable figure without minutes per kind.
        let iters = if batch >= 1000 {
            1
        } else if kind == "gru" {
            2
        } else {
            8
        };
        // The linear kind fits in closed form: time the whole fit on 700 records.
        let n_train = if kind == "linear" { 700 } else { batch * iters };
        let total = n_train + 8;
        if total > pool.len() {
            eprintln!("{label}: needs {total} records");
            continue;
        }
        // The first `total` records: n_train to train on, 4 to validate, 4 to test.
        let mut ds = pool.clone();
        ds.eta.truncate(total * nt);
        for v in ds.responses.values_mut() {
            v.truncate(total * nt);
        }
        ds.ic.truncate(total * 6);
        ds.hs.truncate(total);
        ds.tz.truncate(total);
        ds.seed.truncate(total);
        let mut split = vec![0u8; total];
        split[n_train..n_train + 4].fill(1);
        split[n_train + 4..].fill(2);
        ds.split = Some(split);
        // The machine is shared: the medians of three epochs (after the first) and of three predictions.
        let mut o = p.options.clone();
        o.budget = Budget::Epochs(4);
        if bf16.is_some() {
            o.precision = Precision::Bf16;
        }
        let mut ends = vec![];
        let mut out = match train(
            &ds,
            response,
            &p.spec,
            &o,
            &mut |e| ends.push(e.seconds),
            &AtomicBool::new(false),
        ) {
            Ok(o) => o,
            Err(e) => {
                eprintln!("{label}: {e}");
                continue;
            }
        };
        // The first epoch also includes the setup (normaliser, initialisation, POD's SVD); the linear
        // kind's one fit is all of its "epochs".
        let epoch_s = if kind == "linear" {
            out.train_seconds
        } else {
            median(ends.windows(2).map(|w| w[1] - w[0]).collect())
        };
        let rate = n_train as f64 / epoch_s;
        let n_pred = 1000;
        let eta = &pool.eta[..n_pred * nt];
        if bf16.is_some() {
            out.model.set_precision(Precision::Bf16);
            if !operators::native_bf16() {
                eprintln!("{label}: {}", operators::NO_NATIVE_BF16);
            }
        }
        // As `seakeep predict` and the server predict: with the inference form built once.
        out.model.prepare_for_inference();
        let mut times = vec![];
        let mut y = vec![];
        for _ in 0..3 {
            let t0 = Instant::now();
            y = predict(&out.model, eta, n_pred, None).expect("predict");
            times.push(t0.elapsed().as_secs_f64());
        }
        let pred_s = median(times);
        assert_eq!(y.len(), n_pred * nt);
        println!(
            "{:<18} {:>10} {:>8} {:>14.1} {:>16.2}",
            label,
            out.model.parameters(),
            batch,
            rate,
            pred_s
        );
        // bench/peers/run.sh gives PyTorch the same records per pass
        println!(
            "{label}: {} records per prediction pass",
            out.model.predict_chunk()
        );
    }
}
