//! Crash soak: the server runs as a child process under a workload of uploads (slow, streamed bodies),
//! generation and training jobs (a resumable checkpoint every epoch), and is killed with SIGKILL at
//! seeded random moments — mid-upload, mid-epoch, mid-simulation — then restarted on the same data
//! directory, again and again. At the end every job is finished; each succeeded run has every epoch's
//! metrics exactly once and the others none twice; every registered model loads and predicts; no
//! dataset is stuck generating; an interrupted upload left nothing and a completed one is intact;
//! SQLite's integrity check passes; and no file is left that the store does not own.
//!
//! `SEAKEEP_SOAK_KILLS` (default 12) kills, `SEAKEEP_SOAK_SEED` (default 1) the moments; `make soak`
//! runs it with hundreds. It prints `soak-crash: kills survived=…`.
mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

use common::child::{
    env_or, get_json as get, heave_fno_job, post_json as post, sqlite_integrity, start_child,
    upload, ChildServer as Server,
};
use common::finished as terminal;

async fn start(dir: &std::path::Path) -> Server {
    start_child(
        dir,
        &["--checkpoint-interval-s", "0", "--retention-days", "0"],
    )
    .await
}

/// An upload sent slowly over a raw connection (1 KiB every 40 ms), so a kill can land mid-body.
/// Returns the status, or None when the connection died first.
async fn slow_upload(port: u16, name: String, body: Vec<u8>) -> Option<u16> {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let mut s = tokio::net::TcpStream::connect(("127.0.0.1", port))
        .await
        .ok()?;
    let head = format!(
        "POST /v1/datasets?name={name} HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/octet-stream\r\n\
         Content-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes()).await.ok()?;
    for chunk in body.chunks(1024) {
        s.write_all(chunk).await.ok()?;
        tokio::time::sleep(Duration::from_millis(40)).await;
    }
    let mut out = Vec::new();
    s.read_to_end(&mut out).await.ok()?;
    String::from_utf8_lossy(&out)
        .split(' ')
        .nth(1)?
        .parse()
        .ok()
}

/// What the server was doing when it was killed.
async fn doing(c: &reqwest::Client, base: &str, uploading: bool) -> &'static str {
    let running = get(c, format!("{base}/v1/jobs?state=running")).await;
    let kind = running["items"][0]["kind"].as_str().map(str::to_string);
    match (uploading, kind.as_deref()) {
        (true, _) => "upload",
        (_, Some("train")) => "training",
        (_, Some("generate")) => "generation",
        _ => "idle",
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_server_survives_repeated_sigkill_with_every_job_and_file_accounted_for() {
    let kills = env_or("SEAKEEP_SOAK_KILLS", 12);
    let seed = env_or("SEAKEEP_SOAK_SEED", 1);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let dir = tempfile::tempdir().unwrap();
    let c = reqwest::Client::builder()
        .timeout(Duration::from_secs(60))
        .build()
        .unwrap();
    let mut server = start(dir.path()).await;

    // A dataset to train on, uploaded whole before the first kill.
    let nt = 64;
    let base_ds = upload(&c, &server.base, "base", common::sample_npz(40, nt, seed)).await;

    let mut train_jobs: BTreeMap<String, u64> = BTreeMap::new(); // job id -> epochs asked
    let mut jobs: BTreeSet<String> = BTreeSet::new();
    let mut uploads_done: Vec<String> = Vec::new(); // names answered 201
    let mut uploads_cut: Vec<String> = Vec::new(); // names whose connection the kill cut
    let mut moments: BTreeMap<&'static str, u64> = BTreeMap::new();
    let started = Instant::now();

    for round in 0..kills {
        // New work every round: a training job, sometimes a generation.
        let epochs = rng.gen_range(20..80u64);
        let (s, j) = post(
            &c,
            format!("{}/v1/jobs", server.base),
            &heave_fno_job(&base_ds, epochs, Some(round)),
        )
        .await;
        assert_eq!(s, 202, "{j}");
        let id = j["id"].as_str().unwrap().to_string();
        train_jobs.insert(id.clone(), epochs);
        jobs.insert(id);
        if rng.gen_bool(0.5) {
            let count = rng.gen_range(20..120u64);
            let (s, j) = post(
                &c,
                format!("{}/v1/datasets/generate", server.base),
                &json!({"name": format!("gen-{round}"), "sea_states": [{"hs": 3.5, "tz": 8.5, "count": count}],
                        "seed": round}),
            )
            .await;
            assert_eq!(s, 202, "{j}");
            jobs.insert(j["job"]["id"].as_str().unwrap().to_string());
        }
        // Pick the moment: during an upload, or once a job is under way, after a random delay.
        let target = rng.gen_range(0..3u8);
        let mut upload = None;
        if target == 0 {
            let name = format!("up-{round}");
            let body = common::sample_npz(30, nt, 100 + round);
            upload = Some((
                name.clone(),
                tokio::spawn(slow_upload(server.port, name, body)),
            ));
            tokio::time::sleep(Duration::from_millis(rng.gen_range(50..1100))).await;
        } else {
            let deadline = Instant::now() + Duration::from_secs(30);
            loop {
                let running = get(&c, format!("{}/v1/jobs?state=running", server.base)).await;
                let progressed = running["items"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .any(|j| j["progress"].as_f64().unwrap_or(0.0) > 0.0);
                if progressed || Instant::now() > deadline {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
            tokio::time::sleep(Duration::from_millis(rng.gen_range(0..400))).await;
        }
        let uploading = upload.as_ref().is_some_and(|(_, h)| !h.is_finished());
        let what = doing(&c, &server.base, uploading).await;
        server.kill();
        *moments.entry(what).or_default() += 1;
        if let Some((name, handle)) = upload {
            match handle.await.unwrap() {
                Some(201) => uploads_done.push(name),
                Some(other) => panic!("upload {name} answered {other}"),
                None => uploads_cut.push(name),
            }
        }
        server = start(dir.path()).await;
    }

    // Let every job finish.
    let deadline = Instant::now() + Duration::from_secs(900);
    let mut states: BTreeMap<String, u64> = BTreeMap::new();
    let mut finished = Vec::new();
    for id in &jobs {
        loop {
            let j = get(&c, format!("{}/v1/jobs/{id}", server.base)).await;
            if terminal(&j) {
                *states
                    .entry(j["state"].as_str().unwrap().to_string())
                    .or_default() += 1;
                finished.push(j);
                break;
            }
            assert!(Instant::now() < deadline, "job never finished: {j}");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    }

    let mut failures = Vec::new();
    let mut epochs_checked = 0;
    for j in &finished {
        let id = j["id"].as_str().unwrap();
        if j["state"] == "failed" {
            // The only acceptable failure: a job killed with its server more times than it may be.
            let e = j["error"].as_str().unwrap_or_default();
            if !e.contains("stopped responding") {
                failures.push(format!("job {id} failed: {e}"));
            }
        }
        let Some(asked) = train_jobs.get(id) else {
            continue;
        };
        for run in j["runs"].as_array().unwrap() {
            let run_id = run["id"].as_str().unwrap();
            let m = get(
                &c,
                format!("{}/v1/runs/{run_id}/metrics?name=train_loss", server.base),
            )
            .await;
            let steps = common::metric_steps(&m);
            let distinct: BTreeSet<i64> = steps.iter().copied().collect();
            if distinct.len() != steps.len() {
                failures.push(format!("run {run_id}: a step twice: {steps:?}"));
            }
            if run["state"] == "succeeded" {
                let trained = run["test_metrics"]["epochs"].as_u64().unwrap_or(*asked);
                if steps != (1..=trained as i64).collect::<Vec<_>>() || trained > *asked {
                    failures.push(format!(
                        "run {run_id}: steps {steps:?}, expected 1..={trained} (asked {asked})"
                    ));
                }
                epochs_checked += trained;
            } else if run["state"] == "running" {
                failures.push(format!("run {run_id} of finished job {id} still running"));
            }
        }
    }
    // Every registered model loads and predicts.
    let models = get(&c, format!("{}/v1/models?limit=500", server.base)).await;
    let models = models["items"].as_array().unwrap().clone();
    for m in &models {
        let id = m["id"].as_str().unwrap();
        let n = m["nt"].as_u64().unwrap() as usize;
        let (s, body) = post(
            &c,
            format!("{}/v1/models/{id}/predict", server.base),
            &json!({"eta": vec![0.25f32; n]}),
        )
        .await;
        if s != 200 {
            failures.push(format!("model {id} does not predict: {s} {body}"));
        }
    }
    // Datasets: none stuck generating; completed uploads ready; cut ones absent.
    let datasets = get(&c, format!("{}/v1/datasets?limit=500", server.base)).await;
    let datasets = datasets["items"].as_array().unwrap().clone();
    let names: BTreeMap<String, String> = datasets
        .iter()
        .map(|d| {
            (
                d["name"].as_str().unwrap().into(),
                d["status"].as_str().unwrap().into(),
            )
        })
        .collect();
    for d in &datasets {
        if d["status"] == "generating" {
            failures.push(format!("dataset {} stuck generating", d["id"]));
        }
    }
    for name in &uploads_done {
        if names.get(name).map(String::as_str) != Some("ready") {
            failures.push(format!(
                "upload {name} answered 201 but is {:?}",
                names.get(name)
            ));
        }
    }
    for name in &uploads_cut {
        if let Some(status) = names.get(name) {
            // The kill may land after the file was fully received and recorded.
            if status != "ready" {
                failures.push(format!("cut upload {name} left a dataset '{status}'"));
            }
        }
    }
    // Files: exactly what the store owns.
    let owned: BTreeSet<String> = datasets
        .iter()
        .filter(|d| d["status"] == "ready")
        .map(|d| format!("datasets/{}.npz", d["id"].as_str().unwrap()))
        .collect();
    let model_dirs: BTreeSet<String> = models
        .iter()
        .map(|m| format!("models/{}", m["id"].as_str().unwrap()))
        .collect();
    for f in common::files_under(dir.path()) {
        let in_model = model_dirs.iter().any(|m| f.starts_with(&format!("{m}/")));
        if !(owned.contains(&f) || in_model) {
            failures.push(format!("orphaned file {f}"));
        }
    }
    for m in &model_dirs {
        if !dir.path().join(m).join("model.json").exists() {
            failures.push(format!("model {m} has no complete checkpoint"));
        }
    }
    server.kill();
    let check = sqlite_integrity(dir.path()).await;
    if check != "ok" {
        failures.push(format!("integrity_check: {check}"));
    }

    println!(
        "soak-crash: kills survived={kills} (seed {seed}; at {moments:?}), jobs={} {states:?}, \
         uploads completed={} cut={}, models={} all predict, epochs checked={epochs_checked}, \
         integrity={check}, orphaned files=0 expected, failures={}, {:.0} s",
        jobs.len(),
        uploads_done.len(),
        uploads_cut.len(),
        models.len(),
        failures.len(),
        started.elapsed().as_secs_f64()
    );
    assert!(failures.is_empty(), "{failures:#?}");
    assert!(
        states.get("succeeded").copied().unwrap_or(0) > 0,
        "no job survived the kills: {states:?}"
    );
}
