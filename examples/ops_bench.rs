//! Per-kind throughput of the paper presets on 1,000-point records: training records per second at the
//! preset's batch size and the wall time to predict 1,000 records.
//! Run: `cargo run --release --example ops_bench -- [--threads 2] [--kinds fno,gru,...]`
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use seakeep::dataset::Response;
use seakeep::operators::synthetic::{driven_oscillator, OscillatorConfig};
use seakeep::operators::{predict, preset, train, Budget, KINDS};

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

fn main() {
    let threads: i32 = arg("--threads").and_then(|t| t.parse().ok()).unwrap_or(2);
    tch::set_num_threads(threads);
    let nt = 1000;
    let kinds: Vec<String> = arg("--kinds")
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
    println!("threads={threads} nt={nt} CPU");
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
        let (kind, name, response) = match label.as_str() {
            "gru-case2" => ("gru", "paper-case2", Response::Heave),
            "fno-surge" => ("fno", "paper", Response::Surge),
            k => (k, "paper", Response::Heave),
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
        let n_train = batch * iters;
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
        // The machine is shared: time two epochs and two predictions and keep the faster of each.
        let mut o = p.options.clone();
        o.budget = Budget::Epochs(2);
        let mut ends = vec![];
        let out = match train(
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
        // The first epoch also includes the setup (normaliser, initialisation, POD's SVD).
        let epoch_s = ends[0].min(ends[1] - ends[0]);
        let rate = n_train as f64 / epoch_s;
        let n_pred = 1000;
        let eta = &pool.eta[..n_pred * nt];
        let mut pred_s = f64::INFINITY;
        let mut y = vec![];
        for _ in 0..2 {
            let t0 = Instant::now();
            y = predict(&out.model, eta, n_pred, None).expect("predict");
            pred_s = pred_s.min(t0.elapsed().as_secs_f64());
        }
        assert_eq!(y.len(), n_pred * nt);
        println!(
            "{:<18} {:>10} {:>8} {:>14.1} {:>16.2}",
            label,
            out.model.parameters(),
            batch,
            rate,
            pred_s
        );
    }
}
