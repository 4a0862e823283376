//! Load soak: many concurrent clients on loopback send predictions to a child-process server while a
//! training job runs beside them. Every answer is 200 or 429 (busy, with Retry-After) — never an error,
//! never a dropped connection — and the server's peak memory stays within a bound derived from what it
//! holds at once (see `memory_bound`). Prints requests served, error counts, p50/p99 and peak RSS.
//!
//! `SEAKEEP_LOAD_CLIENTS` (default 16) clients for `SEAKEEP_LOAD_SECONDS` (default 8) seconds;
//! `make soak` runs 64 clients for 60 s.
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};

use serde_json::{json, Value};

mod common;

use common::child::{env_or, get_json, heave_fno_job, start_child, submit, upload, wait_job};

/// Prediction slots of the server under test; requests beyond wait `QUEUE_WAIT_MS`, then get 429.
const SLOTS: u64 = 2;
const QUEUE_WAIT_MS: u64 = 250;
const NT: usize = 1000;

/// A field of /proc/<pid>/status in KiB (VmRSS, VmHWM).
fn proc_kib(pid: u32, field: &str) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find_map(|l| {
            l.strip_prefix(field)?
                .trim_start_matches(':')
                .split_whitespace()
                .next()?
                .parse()
                .ok()
        })
        .unwrap_or(0)
}

/// What the load may add to the server's memory: per prediction slot, the model's weights copied into
/// a forward pass's activations (64 × the checkpoint, generous for an FNO's spectral buffers) plus
/// libtorch's per-thread workspace (32 MiB); per client connection, its request body (~20 bytes a
/// value) parsed into JSON values (~50 bytes each) and the response of the same size, and 1 MiB of
/// socket and task buffers. Everything generous: a leak per request blows through it, a fixed
/// working set does not.
fn memory_bound_kib(checkpoint_bytes: u64, clients: u64) -> u64 {
    let per_slot = 64 * checkpoint_bytes + (32 << 20);
    let per_client = (NT as u64) * (20 + 50 + 20) + (1 << 20);
    (SLOTS * per_slot + clients * per_client) / 1024
}

fn dir_bytes(dir: &std::path::Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten()
                .filter_map(|e| e.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

/// Polls the job until its state is one of `want` (up to 600 s).
async fn wait_state(base: &str, id: &str, want: &[&str]) -> Value {
    wait_job(base, id, 600, |j| {
        want.contains(&j["state"].as_str().unwrap_or_default())
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_predictions_during_training_answer_200_or_429_within_bounded_memory() {
    let clients = env_or("SEAKEEP_LOAD_CLIENTS", 16);
    let seconds = env_or("SEAKEEP_LOAD_SECONDS", 8);
    let dir = tempfile::tempdir().unwrap();
    let server = start_child(
        dir.path(),
        &[
            "--max-concurrent-predictions",
            &SLOTS.to_string(),
            "--predict-queue-wait-ms",
            &QUEUE_WAIT_MS.to_string(),
        ],
    )
    .await;
    let base = server.base.clone();
    let pid = server.child.id();
    let c = reqwest::Client::new();

    // A model to serve, and a long training job to compete with.
    let ds = upload(&c, &base, "load", common::sample_npz(20, NT, 7)).await;
    let j = submit(&c, &base, "/v1/jobs", &heave_fno_job(&ds, 2, None)).await;
    let done = wait_state(&base, j["id"].as_str().unwrap(), &["succeeded", "failed"]).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let model = done["result"]["trials"][0]["model_id"]
        .as_str()
        .unwrap()
        .to_string();
    let checkpoint_bytes = dir_bytes(&dir.path().join("models").join(&model));
    let bg = submit(&c, &base, "/v1/jobs", &heave_fno_job(&ds, 1_000_000, None)).await;
    let bg = bg["id"].as_str().unwrap().to_string();
    wait_state(&base, &bg, &["running"]).await;
    // Warm the model cache, then take the memory baseline.
    let eta: Vec<f32> = (0..NT).map(|i| (i as f32 * 0.12).sin()).collect();
    let body = Arc::new(serde_json::to_vec(&json!({"eta": eta})).unwrap());
    let url = Arc::new(format!("{base}/v1/models/{model}/predict"));
    let warm = c
        .post(url.as_str())
        .header("content-type", "application/json")
        .body(body.to_vec())
        .send()
        .await
        .unwrap();
    assert_eq!(warm.status(), 200);
    let hwm_before = proc_kib(pid, "VmHWM");

    let stop_at = Instant::now() + Duration::from_secs(seconds);
    let mut tasks = Vec::new();
    for _ in 0..clients {
        let (url, body) = (url.clone(), body.clone());
        tasks.push(tokio::spawn(async move {
            let c = reqwest::Client::new();
            let mut latencies_us = Vec::new();
            let mut statuses: BTreeMap<String, u64> = BTreeMap::new();
            while Instant::now() < stop_at {
                let t = Instant::now();
                let r = c
                    .post(url.as_str())
                    .header("content-type", "application/json")
                    .body(body.to_vec())
                    .send()
                    .await;
                let key = match r {
                    Ok(r) => {
                        let s = r.status().as_u16();
                        let retry = r.headers().contains_key("retry-after");
                        let ok = r.bytes().await.is_ok();
                        match (s, retry, ok) {
                            (200, _, true) => {
                                latencies_us.push(t.elapsed().as_micros() as u64);
                                "200".to_string()
                            }
                            (429, true, true) => {
                                // A client honours the answer: back off briefly before retrying.
                                tokio::time::sleep(Duration::from_millis(20)).await;
                                "429".to_string()
                            }
                            (s, r, ok) => format!("{s} retry-after={r} body-read={ok}"),
                        }
                    }
                    Err(e) => format!("connection error: {e}"),
                };
                *statuses.entry(key).or_default() += 1;
            }
            (latencies_us, statuses)
        }));
    }
    let mut latencies = Vec::new();
    let mut statuses: BTreeMap<String, u64> = BTreeMap::new();
    for t in tasks {
        let (l, s) = t.await.unwrap();
        latencies.extend(l);
        for (k, v) in s {
            *statuses.entry(k).or_default() += v;
        }
    }
    let hwm_after = proc_kib(pid, "VmHWM");
    // The training job ran through it all.
    let bg_job = get_json(&c, format!("{base}/v1/jobs/{bg}")).await;
    assert_eq!(bg_job["state"], "running", "{bg_job}");
    let r = c
        .post(format!("{base}/v1/jobs/{bg}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);

    latencies.sort_unstable();
    let pct = |p: f64| -> f64 {
        if latencies.is_empty() {
            return f64::NAN;
        }
        let i = ((latencies.len() as f64 - 1.0) * p).round() as usize;
        latencies[i] as f64 / 1000.0
    };
    let total: u64 = statuses.values().sum();
    let ok = statuses.get("200").copied().unwrap_or(0);
    let busy = statuses.get("429").copied().unwrap_or(0);
    let errors = total - ok - busy;
    let bound = memory_bound_kib(checkpoint_bytes, clients);
    println!(
        "soak-load: {clients} clients x {seconds} s beside a training job: requests={total}, 200={ok}, 429={busy}, \
         errors={errors}, {:.0} predictions/s, p50={:.1} ms, p90={:.1} ms, p99={:.1} ms, max={:.1} ms; \
         peak RSS {} MiB (before load {} MiB, growth {} KiB, bound {} KiB)",
        ok as f64 / seconds as f64,
        pct(0.5),
        pct(0.9),
        pct(0.99),
        pct(1.0),
        hwm_after / 1024,
        hwm_before / 1024,
        hwm_after.saturating_sub(hwm_before),
        bound
    );
    assert_eq!(errors, 0, "answers other than 200 and 429: {statuses:?}");
    assert!(ok > 0, "no prediction succeeded: {statuses:?}");
    assert!(hwm_before > 0, "cannot read the server's memory from /proc");
    assert!(
        hwm_after.saturating_sub(hwm_before) <= bound,
        "peak RSS grew by {} KiB under load, more than the bound of {bound} KiB",
        hwm_after - hwm_before
    );
}
