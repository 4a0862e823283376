//! Prediction latency over HTTP on loopback:
//! `cargo run --release --example http_bench [requests] [kind] [prediction slots] [threads per prediction] [seq]`
//! (`seq`: the sequential one-record phase only).
//! Starts the server in-process on a temporary data directory, generates a small dataset, trains one
//! epoch of the kind's paper preset (the network's size is what matters for latency, not its accuracy),
//! then measures: sequential single-record predictions (p50/p99), a batch of 1,000 records (records
//! split across the prediction's threads, and every op on all of them, interleaved), and
//! 8 concurrent clients.
use std::time::{Duration, Instant};

use seakeep::config::ServeConfig;
use seakeep::server::Application;
use serde_json::{json, Value};

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .unwrap_or_default()
        .split(' ')
        .take(3)
        .collect::<Vec<_>>()
        .join(" ")
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// POSTs `body` (JSON bytes) to `url`.
async fn post(client: &reqwest::Client, url: &str, body: &[u8]) -> reqwest::Response {
    client
        .post(url)
        .header("content-type", "application/json")
        .body(body.to_vec())
        .send()
        .await
        .unwrap()
}

async fn wait(client: &reqwest::Client, base: &str, job: &str) -> Value {
    loop {
        let j: Value = client
            .get(format!("{base}/v1/jobs/{job}"))
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        if ["succeeded", "failed", "cancelled"].contains(&j["state"].as_str().unwrap_or_default()) {
            return j;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

#[tokio::main]
async fn main() {
    let args: Vec<String> = std::env::args().collect();
    let requests: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(500);
    let kind = args.get(2).cloned().unwrap_or_else(|| "fno".into());
    let dir = tempfile::tempdir().unwrap();
    let mut config = ServeConfig::for_data_dir(dir.path());
    config.max_concurrent_predictions = Some(args.get(3).and_then(|s| s.parse().ok()).unwrap_or(2));
    config.predict_threads = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(1);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let app = Application::build(config, listener).await.unwrap();
    let base = format!("http://{}", app.local_addr().unwrap());
    tokio::spawn(app.run_until(std::future::pending()));
    let client = reqwest::Client::new();

    let g: Value = client
        .post(format!("{base}/v1/datasets/generate"))
        .json(&json!({"sea_states": [{"hs": 5.5, "tz": 13.5, "count": 20}], "seed": 1}))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    wait(&client, &base, g["job"]["id"].as_str().unwrap()).await;
    let t: Value = client
        .post(format!("{base}/v1/jobs"))
        .json(&json!({"dataset_id": g["dataset_id"], "response": "heave", "model": kind, "preset": "paper", "epochs": 1}))
        .send().await.unwrap().json().await.unwrap();
    let done = wait(&client, &base, t["id"].as_str().unwrap()).await;
    let model = done["result"]["trials"][0]["model_id"]
        .as_str()
        .expect("trained model")
        .to_string();
    let url = format!("{base}/v1/models/{model}/predict");
    let eta: Vec<f32> = (0..1000)
        .map(|i| 1.5 * ((i as f32) * 0.2 * 0.55).sin())
        .collect();
    let one = serde_json::to_vec(&json!({"eta": eta})).unwrap();

    for _ in 0..20 {
        post(&client, &url, &one).await;
    }
    eprintln!(
        "sequential phase: {requests} requests (pid {})",
        std::process::id()
    );
    let mut lat = Vec::with_capacity(requests);
    let mut compute = Vec::with_capacity(requests);
    let mut bodies = Vec::with_capacity(requests);
    for _ in 0..requests {
        let s = Instant::now();
        let r = post(&client, &url, &one).await;
        assert_eq!(r.status(), 200);
        bodies.push(r.bytes().await.unwrap());
        lat.push(s.elapsed().as_secs_f64() * 1e3);
    }
    // The server's own model time per request (`compute_ms`: the blocking-pool closure), read after the
    // timed loop so that parsing the answers is not timed.
    for b in &bodies {
        let v: Value = serde_json::from_slice(b).unwrap();
        compute.push(v["compute_ms"].as_f64().unwrap());
    }
    lat.sort_by(|a, b| a.total_cmp(b));
    compute.sort_by(|a, b| a.total_cmp(b));
    println!("{kind} paper preset, one 1000-point record, sequential over HTTP: p50 {:.2} ms, p99 {:.2} ms ({requests} requests); \
        server model compute p50 {:.2} ms, p99 {:.2} ms; answer {} bytes; loadavg {}",
        percentile(&lat, 0.5), percentile(&lat, 0.99), percentile(&compute, 0.5), percentile(&compute, 0.99),
        bodies[0].len(), loadavg());
    eprintln!("sequential phase done");

    if args.get(5).map(String::as_str) == Some("seq") {
        return;
    }
    let batch = serde_json::to_vec(&json!({"eta": vec![eta.clone(); 1000]})).unwrap();
    // The batch both ways a prediction can use its threads (the server is in-process, so the
    // process-wide setting reaches it), interleaved: records split across threads (the default), and
    // every op on all the threads.
    let mut times = [Vec::new(), Vec::new()];
    for _ in 0..3 {
        for (way, split) in [true, false].into_iter().enumerate() {
            seakeep::operators::set_split_records(split);
            let s = Instant::now();
            let r = post(&client, &url, &batch).await;
            assert_eq!(r.status(), 200);
            let v: Value = r.json().await.unwrap();
            times[way].push((s.elapsed().as_secs_f64(), v["compute_ms"].as_f64().unwrap()));
        }
    }
    seakeep::operators::set_split_records(true);
    for (way, label) in ["records split across threads", "every op on all threads"]
        .iter()
        .enumerate()
    {
        let t = &mut times[way];
        t.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (wall, compute) = t[1];
        println!("batch of 1000 records ({label}): {:.2} s end to end ({:.0} records/s), of which model compute {:.2} s (median of 3)",
            wall, 1000.0 / wall, compute / 1e3);
    }

    let clients = 8;
    let per = requests / clients;
    let started = Instant::now();
    let mut handles = Vec::new();
    for _ in 0..clients {
        let (client, url, one) = (client.clone(), url.clone(), one.clone());
        handles.push(tokio::spawn(async move {
            let mut out = Vec::new();
            let mut overloaded = 0;
            for _ in 0..per {
                let s = Instant::now();
                let r = post(&client, &url, &one).await;
                match r.status().as_u16() {
                    200 => out.push(s.elapsed().as_secs_f64() * 1e3),
                    429 => overloaded += 1,
                    other => panic!("status {other}"),
                }
                r.bytes().await.unwrap();
            }
            (out, overloaded)
        }));
    }
    let mut all = Vec::new();
    let mut overloaded = 0;
    for h in handles {
        let (l, o) = h.await.unwrap();
        all.extend(l);
        overloaded += o;
    }
    all.sort_by(|a, b| a.total_cmp(b));
    let secs = started.elapsed().as_secs_f64();
    println!("{clients} concurrent clients: {} ok, {overloaded} x 429, {:.0} requests/s, p50 {:.2} ms, p99 {:.2} ms",
        all.len(), all.len() as f64 / secs, percentile(&all, 0.5), percentile(&all, 0.99));
}
