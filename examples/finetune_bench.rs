//! Fine-tuning against training from scratch on a platform variant (issue #17, part 5):
//! `cargo run --release --example finetune_bench -- [--records 60] [--pretension-kn 1500] ...`.
//!
//! The simulator makes two datasets of the same sea states: the base platform (pretension 1000 kN)
//! and a variant with another pretension (other seeds, so other waves). An FNO (paper preset) per
//! response is trained on the base. Then, on 10 % of the variant's training records (its validation
//! and test splits whole), the same budget is spent three ways, per seed: from scratch, fine-tuning
//! the base model with its normaliser kept, and with it refitted. Every figure is on the variant's
//! test split, physical units; the base model as it is (no training on the variant) is beside them.

use std::sync::atomic::AtomicBool;
use std::time::Instant;

use clap::Parser;
use serde_json::{json, Value};

use seakeep::dataset::{select_rows, select_split, Dataset, Response, SPLIT_TEST, SPLIT_TRAIN};
use seakeep::operators::{self, Budget, TrainOptions, TrainedModel, WarmStart};
use seakeep::sea::{generate, SeaStateCount, SimOptions, SimulateRequest, SplitFractions};

#[derive(Debug, Parser)]
struct Args {
    /// Records per sea state of each dataset (three sea states).
    #[arg(long, default_value_t = 60)]
    records: usize,
    /// The variant's line pretension (the base is the default, 1000 kN).
    #[arg(long, default_value_t = 1500.0)]
    pretension_kn: f64,
    /// Epochs of the base model on the base dataset.
    #[arg(long, default_value_t = 40)]
    base_epochs: usize,
    /// Epochs of every training on the variant's 10 % (scratch and fine-tuning alike).
    #[arg(long, default_value_t = 60)]
    epochs: usize,
    /// Fraction of the variant's training records used.
    #[arg(long, default_value_t = 0.1)]
    fraction: f64,
    #[arg(long, default_value = "tension,surge")]
    responses: String,
    #[arg(long, default_value = "1,2")]
    seeds: String,
    #[arg(long, default_value_t = 2)]
    threads: usize,
}

fn dataset(args: &Args, pretension_kn: f64, seed: u64) -> anyhow::Result<Dataset> {
    let states = [(3.5, 8.5), (5.5, 9.5), (7.0, 11.0)]
        .map(|(hs, tz)| SeaStateCount {
            hs,
            tz,
            count: args.records,
        })
        .to_vec();
    let req = SimulateRequest {
        sea_states: states,
        seed,
        split: Some(SplitFractions {
            validation: 0.1,
            test: 0.2,
        }),
        options: SimOptions {
            pretension_kn,
            ..SimOptions::default()
        },
        ..SimulateRequest::default()
    };
    Ok(generate(&req, &|_, _| {}, &AtomicBool::new(false))?)
}

/// The first `fraction` of each sea state's training records, and every validation and test record.
fn subset(ds: &Dataset, fraction: f64) -> anyhow::Result<Dataset> {
    let split = ds.split.as_ref().expect("generated with a split");
    let mut keep = Vec::new();
    let mut states: Vec<(u64, u64)> = Vec::new();
    for i in 0..ds.len() {
        let key = (ds.hs[i].to_bits(), ds.tz[i].to_bits());
        if !states.contains(&key) {
            states.push(key);
        }
    }
    for key in states {
        let of_state: Vec<usize> = (0..ds.len())
            .filter(|&i| (ds.hs[i].to_bits(), ds.tz[i].to_bits()) == key)
            .collect();
        let train: Vec<usize> = of_state
            .iter()
            .copied()
            .filter(|&i| split[i] == SPLIT_TRAIN)
            .collect();
        let n = ((train.len() as f64 * fraction).round() as usize).max(1);
        keep.extend_from_slice(&train[..n.min(train.len())]);
        keep.extend(
            of_state
                .iter()
                .copied()
                .filter(|&i| split[i] != SPLIT_TRAIN),
        );
    }
    keep.sort_unstable();
    Ok(select_rows(ds, &keep)?)
}

/// Test MSE and relative L2 of `model` on `ds`'s test split, physical units.
fn test_error(model: &TrainedModel, ds: &Dataset, response: Response) -> anyhow::Result<Value> {
    let t = select_split(ds, SPLIT_TEST)?;
    let pred = operators::predict(model, &t.eta, t.len(), None)?;
    let truth = &t.responses[&response];
    let se: f64 = pred
        .iter()
        .zip(truth)
        .map(|(p, y)| (*p as f64 - *y as f64).powi(2))
        .sum();
    let nt = t.nt();
    let rel: f64 = (0..t.len())
        .map(|r| {
            let (mut num, mut den) = (0.0, 0.0);
            for i in r * nt..(r + 1) * nt {
                num += (pred[i] as f64 - truth[i] as f64).powi(2);
                den += (truth[i] as f64).powi(2);
            }
            (num / den.max(1e-30)).sqrt()
        })
        .sum::<f64>()
        / t.len() as f64;
    Ok(json!({"test_mse": se / pred.len() as f64, "test_rel_l2": rel}))
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let seeds: Vec<u64> = args
        .seeds
        .split(',')
        .map(|s| s.trim().parse())
        .collect::<Result<_, _>>()?;
    let responses: Vec<Response> = args
        .responses
        .split(',')
        .map(|r| Response::parse(r.trim()).ok_or_else(|| anyhow::anyhow!("unknown response {r}")))
        .collect::<anyhow::Result<_>>()?;
    tch::set_num_threads(args.threads as i32);
    let started = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build()?;
    let (base, variant) = pool.install(|| -> anyhow::Result<_> {
        Ok((
            dataset(&args, 1000.0, 11)?,
            dataset(&args, args.pretension_kn, 12)?,
        ))
    })?;
    let small = subset(&variant, args.fraction)?;
    let count = |d: &Dataset, c: u8| {
        d.split
            .as_ref()
            .unwrap()
            .iter()
            .filter(|s| **s == c)
            .count()
    };
    eprintln!(
        "simulated {} + {} records in {:.1} s; variant subset: {} train, {} validation, {} test",
        base.len(),
        variant.len(),
        started.elapsed().as_secs_f64(),
        count(&small, 0),
        count(&small, 1),
        count(&small, 2)
    );
    let cancel = AtomicBool::new(false);
    let mut rows = Vec::new();
    for &response in &responses {
        let p = operators::preset("fno", "paper", response, base.nt(), false)?;
        let options = |epochs: usize, seed: u64| TrainOptions {
            budget: Budget::Epochs(epochs),
            seed,
            threads: Some(args.threads),
            ..p.options.clone()
        };
        let t0 = Instant::now();
        let parent = operators::train(
            &base,
            response,
            &p.spec,
            &options(args.base_epochs, 0),
            &mut |_| {},
            &cancel,
        )?;
        eprintln!(
            "{}: base model {} epochs in {:.1} s, base test rel L2 {:.4}",
            response.name(),
            args.base_epochs,
            t0.elapsed().as_secs_f64(),
            parent.test.rel_l2
        );
        let zero_shot = test_error(&parent.model, &variant, response)?;
        for &seed in &seeds {
            let mut row =
                json!({"response": response.name(), "seed": seed, "base_on_variant": zero_shot});
            for (name, keep) in [
                ("scratch", None),
                ("finetune_keep", Some(true)),
                ("finetune_refit", Some(false)),
            ] {
                let warm = keep.map(|keep_normalizer| WarmStart {
                    from: &parent.model,
                    keep_normalizer,
                });
                let t = Instant::now();
                let options = options(args.epochs, seed);
                let training = operators::Training {
                    dataset: &small,
                    responses: &[response],
                    spec: &p.spec,
                    options: &options,
                    start: operators::StartFrom {
                        resume: None,
                        warm: warm.as_ref(),
                    },
                };
                let out = training.run(&mut |_| {}, &cancel)?;
                let mut e = test_error(&out.model, &variant, response)?;
                e["seconds"] = json!(t.elapsed().as_secs_f64());
                e["best_epoch"] = json!(out.best_epoch);
                row[name] = e;
            }
            eprintln!("{row}");
            rows.push(row);
        }
    }
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let report = json!({
        "args": {"records_per_state": args.records, "pretension_kn": args.pretension_kn,
                 "base_epochs": args.base_epochs, "epochs": args.epochs, "fraction": args.fraction,
                 "threads": args.threads},
        "train_records": {"base": count(&base, 0), "variant_subset": count(&small, 0)},
        "test_records": count(&variant, 2),
        "rows": rows,
        "seconds": started.elapsed().as_secs_f64(),
        "loadavg_at_end": load.trim(),
    });
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(())
}
