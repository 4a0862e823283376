//! Two ways to spend several cores on one big prediction, side by side in one run: the records split
//! across threads of one libtorch thread each (the default) and every pass on all the
//! libtorch threads (`operators::set_split_records(false)`, what a plain PyTorch loop does). Paper FNO (heave),
//! untrained weights (the cost does not depend on them), 1,000 records of 1,000 points.
//! `cargo run --release --example par_predict -- [threads] [--bf16]` (env REPS: repetitions, 5; N: records;
//! NPZ: a dataset whose wave records to predict instead of random numbers; MODEL: a checkpoint directory
//! to predict with instead of the untrained paper FNO; CHUNKS: records per pass to compare instead, as
//! "4,16", each on 1 thread and split over the threads, `operators::set_predict_chunk`).
use std::time::Instant;

use seakeep::bench::median;
use seakeep::dataset::Response;
use seakeep::operators::{self, Normalizer, TrainedModel};
use tch::{Device, Kind, Tensor};

fn env(name: &str, default: i64) -> i64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let threads: i32 = args.iter().find_map(|a| a.parse().ok()).unwrap_or(2);
    let (reps, n) = (env("REPS", 5) as usize, env("N", 1000));
    let nt = 1000;
    let norm = Normalizer::identity(1);
    let p = operators::preset("fno", "paper", Response::Heave, nt, false)?;
    let mut model = match std::env::var("MODEL") {
        // A checkpoint directory (`seakeep train`) instead of untrained weights.
        Ok(dir) => operators::load_checkpoint(std::path::Path::new(&dir))?,
        Err(_) => TrainedModel::new(&p.spec, Response::Heave, norm, String::new())?,
    };
    if args.iter().any(|a| a == "--bf16") {
        model.set_precision(operators::Precision::Bf16);
    }
    model.prepare_for_inference();
    tch::manual_seed(1);
    let eta = match std::env::var("NPZ") {
        // Wave records of a dataset (`seakeep simulate`) instead of random numbers.
        Ok(path) => {
            let input = seakeep::dataset::read_inputs_path(&path, &Default::default())?;
            anyhow::ensure!(
                input.nt == nt && input.n as i64 >= n,
                "{path}: need {n} records of {nt} points"
            );
            Tensor::from_slice(&input.eta[..n as usize * nt]).view([n, nt as i64])
        }
        Err(_) => Tensor::randn([n, nt as i64], (Kind::Float, Device::Cpu)),
    };
    let time = |model: &TrainedModel, t: i32| -> anyhow::Result<(f64, Tensor)> {
        tch::set_num_threads(t);
        let mut times = Vec::new();
        let mut out = None;
        for _ in 0..reps {
            let s = Instant::now();
            out = Some(model.predict_tensor(&eta, None, None)?);
            times.push(s.elapsed().as_secs_f64());
        }
        Ok((median(times), out.expect("at least one repetition")))
    };
    println!("paper FNO, {n} records, median of {reps}; threads={threads}");
    if let Ok(chunks) = std::env::var("CHUNKS") {
        let chunks: Vec<i64> = chunks
            .split(',')
            .filter_map(|c| c.trim().parse().ok())
            .collect();
        println!(
            "records per pass the network picks on this CPU: {} (L2 {:?} bytes)",
            model.predict_chunk(),
            operators::l2_cache_bytes()
        );
        for round in 1..=3 {
            let mut line = format!("round {round}:");
            let mut first = None;
            for &c in &chunks {
                operators::set_predict_chunk(c);
                let (one, a) = time(&model, 1)?;
                let (split, b) = time(&model, threads)?;
                let base = first.get_or_insert(a);
                let diff = (&*base - &b).abs().max().double_value(&[]);
                line += &format!(" | {c} a pass: 1 thread {one:.3} s, {threads} threads {split:.3} s (max |difference| {diff:.1e})");
            }
            println!("{line}");
        }
        operators::set_predict_chunk(0);
        return Ok(());
    }
    for round in 1..=3 {
        operators::set_split_records(false);
        let (one, _) = time(&model, 1)?;
        let (intra, a) = time(&model, threads)?;
        operators::set_split_records(true);
        let (split, b) = time(&model, threads)?;
        let diff = (&a - &b).abs().max().double_value(&[]);
        println!(
            "round {round}: 1 thread {one:.3} s | {threads} libtorch threads per pass {intra:.3} s | records split over {threads} threads {split:.3} s (x{:.2}; max |difference| {diff:.1e})",
            intra / split
        );
    }
    Ok(())
}
