//! What one prediction costs when calls are spaced out, as a live stream spaces them (one a second),
//! against calls back to back: the wall time of a one-record call of a prepared multi-response FNO
//! (heave's 50-mode paper preset, four outputs, untrained weights) and the page faults it takes, after
//! gaps of 0, 10 ms, 100 ms and 1 s. With `--malloc-keep`, glibc is first told to keep freed memory
//! (no trimming, no mmap for big blocks), as the server does at start-up.
//! `cargo run --release --example cold_call -- [calls per gap] [--malloc-keep] [--bf16] [--spin]
//! [--gaps=0,10,100,1000]` (`--spin`: wait the gaps out busy, so that the core never idles).
use std::time::{Duration, Instant};

use seakeep::dataset::Response;
use seakeep::operators::{self, Normalizer, TrainedModel};

/// Minor page faults of this thread so far (`/proc/thread-self/stat`, field 10).
fn minor_faults() -> u64 {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").unwrap_or_default();
    // the command name (field 2) may hold spaces: count fields after its closing parenthesis
    let rest = stat.rsplit_once(')').map(|(_, r)| r).unwrap_or("");
    rest.split_whitespace()
        .nth(7)
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

fn quantile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let calls: usize = args.iter().find_map(|a| a.parse().ok()).unwrap_or(20);
    if args.iter().any(|a| a == "--malloc-keep") {
        seakeep::server::keep_freed_memory();
    }
    let spin = args.iter().any(|a| a == "--spin");
    let nt = 1000;
    let responses = [
        Response::Heave,
        Response::Pitch,
        Response::Tension,
        Response::Surge,
    ];
    let norm = Normalizer::identity(responses.len());
    let mut p = operators::preset("fno", "paper", Response::Heave, nt, false)?;
    p.spec.io_mut().outputs = responses.len();
    let mut model = TrainedModel::new(&p.spec, Response::Heave, norm, String::new())?;
    model.meta.responses = responses.to_vec();
    if args.iter().any(|a| a == "--bf16") {
        model.set_precision(operators::Precision::Bf16);
    }
    model.prepare_for_inference();
    println!("{}", serde_json::to_string(model.spec())?);
    tch::set_num_threads(1);
    let eta: Vec<f32> = (0..nt).map(|i| (0.3 * i as f32).sin()).collect();
    for _ in 0..5 {
        operators::predict(&model, &eta, 1, None)?;
    }
    println!("gap      calls  p50 ms  p90 ms  max ms  faults/call (median)");
    let gaps: Vec<u64> = args
        .iter()
        .find_map(|a| a.strip_prefix("--gaps="))
        .map(|g| g.split(',').filter_map(|v| v.parse().ok()).collect())
        .unwrap_or_else(|| vec![0, 10, 100, 1000]);
    for gap_ms in gaps {
        let mut times = Vec::new();
        let mut faults = Vec::new();
        for _ in 0..calls {
            if spin {
                let until = Instant::now() + Duration::from_millis(gap_ms);
                while Instant::now() < until {
                    std::hint::spin_loop();
                }
            } else {
                std::thread::sleep(Duration::from_millis(gap_ms));
            }
            let f0 = minor_faults();
            let t = Instant::now();
            operators::predict(&model, &eta, 1, None)?;
            times.push(t.elapsed().as_secs_f64() * 1e3);
            faults.push((minor_faults() - f0) as f64);
        }
        let max = times.iter().copied().fold(0.0, f64::max);
        println!(
            "{:>5} ms {calls:>6} {:>7.2} {:>7.2} {max:>7.2} {:>8.0}",
            gap_ms,
            quantile(times.clone(), 0.5),
            quantile(times, 0.9),
            quantile(faults, 0.5)
        );
    }
    Ok(())
}
