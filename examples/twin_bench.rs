//! The digital twin's figures on this machine, end to end over loopback:
//! `cargo run --release --example twin_bench -- [--epochs 40] [--streams 50] [--hold-s 60] ...`. An
//! in-process server (port 0, temporary data directory) generates a dataset with the simulator,
//! trains one FNO (paper preset) per response (with `--multi`, one multi-response FNO for the four,
//! heave's 50-mode preset),
//! bundles them into a platform, then measures
//! - one stream in real time (one update per second of samples): per-update round trip and server
//!   compute, p50 / p99, and the error against the record's truth;
//! - `--streams` concurrent real-time streams held for `--hold-s` seconds: chunks sent and answered;
//! - an extreme-tension assessment against the simulator on the same seeds (`compare_simulator`).

use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use serde_json::{json, Value};

use clap::Parser;
use seakeep::config::ServeConfig;
use seakeep::server::Application;

/// The client of `seakeep stream`, shared with the command line.
#[allow(dead_code)]
#[path = "../src/cli/stream.rs"]
mod stream;

#[derive(Debug, Parser)]
pub struct TwinBenchArgs {
    /// Training epochs of each response's FNO.
    #[arg(long, default_value_t = 40)]
    pub epochs: usize,
    /// Records per sea state of the training dataset (three sea states).
    #[arg(long, default_value_t = 100)]
    pub records: usize,
    /// Updates of the single real-time stream.
    #[arg(long, default_value_t = 120)]
    pub updates: usize,
    /// Concurrent streams of the hold test, and how long they are held.
    #[arg(long, default_value_t = 50)]
    pub streams: usize,
    #[arg(long, default_value_t = 60.0)]
    pub hold_s: f64,
    /// The assessment's sea state, duration and seeds.
    #[arg(long, default_value_t = 8.0)]
    pub hs: f64,
    #[arg(long, default_value_t = 11.0)]
    pub tz: f64,
    #[arg(long, default_value_t = 10800.0)]
    pub duration_s: f64,
    #[arg(long, default_value = "1,2,3")]
    pub seeds: String,
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// One multi-response FNO (paper preset, four output channels) instead of one FNO per response:
    /// one model call per update instead of four.
    #[arg(long)]
    pub multi: bool,
}

fn main() -> anyhow::Result<()> {
    let args = TwinBenchArgs::parse();
    let dir = tempfile_dir()?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    let result = runtime.block_on(bench(&args, &dir));
    let _ = std::fs::remove_dir_all(&dir);
    let summary = result?;
    println!("{}", serde_json::to_string_pretty(&summary)?);
    Ok(())
}

fn tempfile_dir() -> anyhow::Result<std::path::PathBuf> {
    let dir = std::env::temp_dir().join(format!("seakeep-twin-bench-{}", uuid::Uuid::new_v4()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}

async fn wait_job(client: &reqwest::Client, base: &str, id: &str) -> anyhow::Result<Value> {
    loop {
        let job: Value = client
            .get(format!("{base}/v1/jobs/{id}"))
            .send()
            .await?
            .json()
            .await?;
        match job["state"].as_str() {
            Some("succeeded") => return Ok(job),
            Some("failed") | Some("cancelled") => {
                bail!("job {id} ended {}: {}", job["state"], job["error"])
            }
            _ => tokio::time::sleep(Duration::from_millis(250)).await,
        }
    }
}

async fn post(client: &reqwest::Client, url: String, body: Value) -> anyhow::Result<Value> {
    let r = client.post(&url).json(&body).send().await?;
    let status = r.status();
    let v: Value = r.json().await?;
    if !status.is_success() {
        bail!("POST {url} -> {status}: {v}");
    }
    Ok(v)
}

async fn bench(args: &TwinBenchArgs, dir: &std::path::Path) -> anyhow::Result<Value> {
    let mut config = ServeConfig::for_data_dir(dir);
    config.workers = 1;
    config.threads = Some(args.threads);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
    let app = Application::build(config, listener).await?;
    let base = format!("http://{}", app.local_addr()?);
    tokio::spawn(app.run_until(std::future::pending()));
    let client = reqwest::Client::new();
    let t0 = Instant::now();

    let n = args.records;
    let gen = post(
        &client,
        format!("{base}/v1/datasets/generate"),
        json!({"name": "twin-bench", "seed": 7, "split": {"validation": 0.1, "test": 0.1},
               "sea_states": [{"hs": 3.5, "tz": 8.5, "count": n}, {"hs": 5.5, "tz": 9.5, "count": n},
                              {"hs": 8.0, "tz": 11.0, "count": n}]}),
    )
    .await?;
    wait_job(
        &client,
        &base,
        gen["job"]["id"].as_str().unwrap_or_default(),
    )
    .await?;
    let dataset_id = gen["dataset_id"].as_str().unwrap_or_default().to_string();
    eprintln!(
        "dataset {dataset_id} ready in {:.0} s",
        t0.elapsed().as_secs_f64()
    );

    let mut models = serde_json::Map::new();
    let mut test_metrics = serde_json::Map::new();
    let responses = ["surge", "heave", "pitch", "tension"];
    let jobs: Vec<Value> = if args.multi {
        // heave first: the network takes the first response's preset, the 50-mode FNO of table S3
        // (surge's preset has 501 modes, ten times the weights to read per call).
        vec![json!({"responses": ["heave", "pitch", "tension", "surge"]})]
    } else {
        responses.iter().map(|r| json!({"response": r})).collect()
    };
    let mut multi_model = None;
    for mut body in jobs {
        let t = Instant::now();
        for (k, v) in [
            ("dataset_id", json!(dataset_id)),
            ("model", json!("fno")),
            ("preset", json!("paper")),
            ("epochs", json!(args.epochs)),
            ("seed", json!(1)),
        ] {
            body[k] = v;
        }
        let job = post(&client, format!("{base}/v1/jobs"), body.clone()).await?;
        let done = wait_job(&client, &base, job["id"].as_str().unwrap_or_default()).await?;
        let trial = &done["result"]["trials"][0];
        if args.multi {
            multi_model = Some(trial["model_id"].clone());
            test_metrics = trial["test"]["per_response"]
                .as_object()
                .cloned()
                .unwrap_or_default();
        } else {
            let r = body["response"].as_str().unwrap_or_default().to_string();
            models.insert(r.clone(), trial["model_id"].clone());
            test_metrics.insert(r, trial["test"].clone());
        }
        eprintln!(
            "{}: trained in {:.0} s, test {}",
            body.get("response").unwrap_or(&body["responses"]),
            t.elapsed().as_secs_f64(),
            trial["test"]
        );
    }
    let platform_body = match &multi_model {
        Some(m) => json!({"name": "bench-semisub", "model": m}),
        None => json!({"name": "bench-semisub", "models": models}),
    };
    let platform = post(&client, format!("{base}/v1/platforms"), platform_body).await?;
    let pid = platform["id"].as_str().unwrap_or_default().to_string();

    // The dataset file holds the test records the stream replays.
    let bytes = client
        .get(format!("{base}/v1/datasets/{dataset_id}/download"))
        .send()
        .await?
        .bytes()
        .await?;
    let input = dir.join("bench-dataset.npz");
    std::fs::write(&input, &bytes).context("writing the dataset file")?;
    let stream_args = |streams: usize, seconds: f64| stream::StreamArgs {
        platform: pid.clone(),
        input: input.clone(),
        record: None,
        server: base.clone(),
        chunk: None,
        speed: 1.0,
        measured: false,
        streams,
        seconds: Some(seconds),
        api_token: None,
    };
    let dt = platform["dt"].as_f64().unwrap_or(0.2);
    let chunk_s = (1.0 / dt).round() * dt;
    let single = {
        let a = stream_args(1, args.updates as f64 * chunk_s);
        tokio::task::spawn_blocking(move || stream::run_report(a)).await??
    };
    eprintln!("one stream: {single}");
    let hold = {
        let a = stream_args(args.streams, args.hold_s);
        tokio::task::spawn_blocking(move || stream::run_report(a)).await??
    };
    eprintln!("{} streams: {hold}", args.streams);

    let seeds: Vec<u64> = args
        .seeds
        .split(',')
        .map(|s| s.trim().parse())
        .collect::<Result<_, _>>()
        .context("--seeds: comma-separated integers")?;
    let t = Instant::now();
    let job = post(
        &client,
        format!("{base}/v1/platforms/{pid}/assess"),
        json!({"hs": args.hs, "tz": args.tz, "duration_s": args.duration_s, "seeds": seeds,
               "compare_simulator": true}),
    )
    .await?;
    let assessed = wait_job(&client, &base, job["id"].as_str().unwrap_or_default()).await?;
    eprintln!("assessment in {:.0} s", t.elapsed().as_secs_f64());
    let result = &assessed["result"];
    Ok(json!({
        "machine_threads": args.threads,
        "models": {"kind": "fno", "preset": "paper", "epochs": args.epochs, "multi_response": args.multi,
                   "test_metrics": test_metrics},
        "single_stream": single,
        "hold": hold,
        "assessment": {
            "request": {"hs": args.hs, "tz": args.tz, "duration_s": args.duration_s, "seeds": seeds},
            "predicted": result["statistics"],
            "simulator": result["simulator"],
            "difference": result["difference"],
            "seconds": result["seconds"],
        },
        "total_seconds": t0.elapsed().as_secs_f64(),
    }))
}
