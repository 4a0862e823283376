//! What the prepared inference form (`TrainedModel::prepare_for_inference`, what the server does to
//! every model it loads) buys, side by side in one process: each kind's paper preset (untrained
//! weights: the cost does not depend on them) predicting one record and a batch, unprepared and
//! prepared, the two alternating in each round. For the FNO the prepared form is its spectral weight
//! blocks and DFT bases; for DeepONet and W-DeepONet, their trunk evaluated once on the time grid.
//! `cargo run --release --example prepared_predict -- [threads]` (env KINDS: kind:response pairs,
//! "deeponet:heave,deeponet:tension,deeponet:surge,w-deeponet:surge,fno:heave"; N: batch records,
//! 1000; REPS: calls per median, 20 for one record and 3 for the batch; ROUNDS: 3).
use std::time::Instant;

use seakeep::bench::median;
use seakeep::dataset::Response;
use seakeep::operators::{self, predict, Normalizer, TrainedModel};

fn env(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> anyhow::Result<()> {
    let threads: i32 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(2);
    let (n, rounds) = (env("N", 1000), env("ROUNDS", 3));
    let kinds = std::env::var("KINDS").unwrap_or_else(|_| {
        "deeponet:heave,deeponet:tension,deeponet:surge,w-deeponet:surge,fno:heave".into()
    });
    let nt = 1000;
    let norm = Normalizer::identity(1);
    tch::set_num_threads(threads);
    let eta: Vec<f32> = (0..n * nt)
        .map(|i| (i as f32 * 0.013).sin() + 0.3 * (i as f32 * 0.0041).cos())
        .collect();
    println!("threads={threads}, untrained paper presets, medians within a round; {rounds} rounds");
    for pair in kinds.split(',') {
        let (kind, response) = pair.split_once(':').unwrap_or((pair, "heave"));
        let response = Response::parse(response)
            .ok_or_else(|| anyhow::anyhow!("unknown response in '{pair}'"))?;
        let spec = operators::preset(kind, "paper", response, nt, false)?.spec;
        // The same seed, the same weights.
        tch::manual_seed(1);
        let plain = TrainedModel::new(&spec, response, norm.clone(), String::new())?;
        tch::manual_seed(1);
        let mut prepared = TrainedModel::new(&spec, response, norm.clone(), String::new())?;
        prepared.prepare_for_inference();
        let time = |model: &TrainedModel, records: usize, reps: usize| -> anyhow::Result<f64> {
            let mut t = Vec::with_capacity(reps);
            for _ in 0..reps {
                let s = Instant::now();
                predict(model, &eta[..records * nt], records, None)?;
                t.push(s.elapsed().as_secs_f64());
            }
            Ok(median(t))
        };
        let (mut one, mut batch) = (vec![], vec![]);
        for _ in 0..rounds {
            one.push((
                time(&plain, 1, env("REPS", 20))?,
                time(&prepared, 1, env("REPS", 20))?,
            ));
            batch.push((
                time(&plain, n, env("REPS", 3))?,
                time(&prepared, n, env("REPS", 3))?,
            ));
        }
        let show = |v: &[(f64, f64)], scale: f64, unit: &str| {
            v.iter()
                .map(|(a, b)| {
                    format!(
                        "{:.2} -> {:.2} {unit} (x{:.2})",
                        a * scale,
                        b * scale,
                        a / b
                    )
                })
                .collect::<Vec<_>>()
                .join(", ")
        };
        println!(
            "{pair:<18} {} params | 1 record: {} | {n} records: {}",
            plain.parameters(),
            show(&one, 1e3, "ms"),
            show(&batch, 1.0, "s")
        );
    }
    Ok(())
}
