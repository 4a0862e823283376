//! Benchmark of record generation: `cargo run --release --example sim_bench [records] [threads]`.
//! Prints medians of 3 runs of records/s for 200 s zero-IC and 600 s varying-IC records.
use seakeep::sea::*;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() -> Result<(), SeaError> {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let threads: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| SeaError::invalid("threads", e.to_string()))?;
    let t0 = Instant::now();
    let sim = Simulator::mss_default()?;
    println!(
        "simulator build (parse WAMIT, kernel, mooring table): {:.1} ms",
        t0.elapsed().as_secs_f64() * 1e3
    );
    // split of one record's cost
    let sea = SeaState::from_hs_tz(5.5, 9.5, &SpectrumOptions::default())?;
    let comps = sim.components(&sea, 1);
    let t = Instant::now();
    let reps = 20;
    for _ in 0..reps {
        std::hint::black_box(sim.wave_forcing(&comps, 4000));
    }
    println!(
        "wave + force synthesis (FFTs): {:.2} ms/record",
        t.elapsed().as_secs_f64() * 1e3 / reps as f64
    );
    let cancel = AtomicBool::new(false);
    for (label, initial, count) in [
        ("zero-IC 200 s", InitialConditions::Zero, n),
        (
            "varying-IC 600 s",
            InitialConditions::Varying,
            (n / 3).max(1),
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
            "{label}: {count} records on {threads} threads in {med:.2} s (median of 3) = {:.0} records/s",
            count as f64 / med
        );
    }
    Ok(())
}
