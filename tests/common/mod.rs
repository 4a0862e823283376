//! Test harness: each test gets its own server on port 0 over its own temporary data directory.
#![allow(dead_code)]

pub mod child;
pub mod ops;
pub mod twin;

use std::net::SocketAddr;

use seakeep::config::ServeConfig;
use seakeep::server::Application;

pub struct TestApp {
    pub addr: SocketAddr,
    pub client: reqwest::Client,
    pub dir: tempfile::TempDir,
}

impl TestApp {
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{}", self.addr, path)
    }

    /// GET `path`: the response as it came, whatever the status.
    pub async fn get(&self, path: &str) -> reqwest::Response {
        self.client.get(self.url(path)).send().await.expect("GET")
    }

    /// DELETE `path`: the response as it came.
    pub async fn delete(&self, path: &str) -> reqwest::Response {
        self.client
            .delete(self.url(path))
            .send()
            .await
            .expect("DELETE")
    }

    /// GET `path` and read the body as text to its end (an event stream until the server ends it).
    pub async fn get_text(&self, path: &str) -> String {
        self.get(path).await.text().await.expect("text body")
    }

    /// GET `path` and parse the body as JSON, whatever the status.
    pub async fn get_json(&self, path: &str) -> serde_json::Value {
        self.get(path).await.json().await.expect("JSON body")
    }

    /// POST `body` as it is (no content type set) to `path`: the response as it came.
    pub async fn post_bytes(
        &self,
        path: &str,
        body: impl Into<reqwest::Body>,
    ) -> reqwest::Response {
        self.client
            .post(self.url(path))
            .body(body)
            .send()
            .await
            .expect("POST")
    }
}

pub async fn spawn_app() -> TestApp {
    spawn_app_with(|_| {}).await
}

pub async fn spawn_app_with(edit: impl FnOnce(&mut ServeConfig)) -> TestApp {
    let dir = tempfile::tempdir().expect("temp dir");
    let mut config = ServeConfig::for_data_dir(dir.path());
    edit(&mut config);
    let listener = tokio::net::TcpListener::bind(config.bind)
        .await
        .expect("bind");
    serve(dir, config, listener).await
}

/// A server with the default configuration on a listener the caller made (e.g. with small buffers).
pub async fn spawn_app_on(listener: tokio::net::TcpListener) -> TestApp {
    let dir = tempfile::tempdir().expect("temp dir");
    let config = ServeConfig::for_data_dir(dir.path());
    serve(dir, config, listener).await
}

async fn serve(
    dir: tempfile::TempDir,
    config: ServeConfig,
    listener: tokio::net::TcpListener,
) -> TestApp {
    let app = Application::build(config, listener)
        .await
        .expect("build app");
    let addr = app.local_addr().expect("addr");
    tokio::spawn(app.run_until(std::future::pending()));
    TestApp {
        addr,
        client: reqwest::Client::new(),
        dir,
    }
}

/// Asserts the body is the API's error shape with `code`, and returns its message.
pub async fn expect_error(response: reqwest::Response, status: u16, code: &str) -> String {
    assert_eq!(response.status().as_u16(), status, "status");
    assert!(
        response
            .headers()
            .get("content-type")
            .and_then(|v| v.to_str().ok())
            .is_some_and(|v| v.starts_with("application/json")),
        "error body must be JSON"
    );
    let body: serde_json::Value = response.json().await.expect("json error body");
    assert_eq!(body["error"]["code"], code, "error code in {body}");
    let message = body["error"]["message"]
        .as_str()
        .expect("message")
        .to_string();
    assert!(!message.is_empty());
    message
}

/// Whether a job (as `GET /v1/jobs/{id}` shows it) is in a terminal state.
pub fn finished(job: &serde_json::Value) -> bool {
    ["succeeded", "failed", "cancelled"].contains(&job["state"].as_str().unwrap_or_default())
}

/// Polls a job until it reaches a terminal state (or `timeout_s` passes) and returns it.
pub async fn wait_for_job(app: &TestApp, id: &str, timeout_s: u64) -> serde_json::Value {
    wait_until(app, id, timeout_s, finished).await
}

/// Polls a job until `pred` holds for it.
pub async fn wait_until(
    app: &TestApp,
    id: &str,
    timeout_s: u64,
    pred: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(timeout_s);
    loop {
        let job = app.get_json(&format!("/v1/jobs/{id}")).await;
        if pred(&job) {
            return job;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "job {id} not as expected after {timeout_s} s: {job}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
}

impl TestApp {
    /// POST `body` as JSON to `path`.
    pub async fn post_json(&self, path: &str, body: &serde_json::Value) -> reqwest::Response {
        self.client
            .post(self.url(path))
            .json(body)
            .send()
            .await
            .expect("POST")
    }

    /// POST `body` as JSON to `path` and parse the answer as JSON, whatever the status.
    pub async fn post_for_json(&self, path: &str, body: &serde_json::Value) -> serde_json::Value {
        self.post_json(path, body)
            .await
            .json()
            .await
            .expect("JSON body")
    }

    /// POST `body` as JSON to `path`, which must answer `status`; the answer's JSON.
    pub async fn post_expecting(
        &self,
        path: &str,
        body: &serde_json::Value,
        status: u16,
    ) -> serde_json::Value {
        let r = self.post_json(path, body).await;
        let got = r.status();
        let text = r.text().await.expect("text body");
        assert_eq!(got, status, "POST {path}: {text}");
        serde_json::from_str(&text).expect("JSON body")
    }

    /// POST `body` as JSON to `path`, which must answer 200; the answer's JSON.
    pub async fn post_ok(&self, path: &str, body: &serde_json::Value) -> serde_json::Value {
        self.post_expecting(path, body, 200).await
    }

    /// POST `body` as JSON to `path`, which must accept it (202); the answer's JSON.
    pub async fn post_accepted(&self, path: &str, body: &serde_json::Value) -> serde_json::Value {
        self.post_expecting(path, body, 202).await
    }

    /// POST with no body to `path`: the response as it came.
    pub async fn post_empty(&self, path: &str) -> reqwest::Response {
        self.client.post(self.url(path)).send().await.expect("POST")
    }

    /// Submits `body` to `POST /v1/jobs`, which must accept it (202), and waits (up to 300 s) until the
    /// job succeeded; returns the finished job.
    pub async fn run_job(&self, body: serde_json::Value) -> serde_json::Value {
        let job = self.post_accepted("/v1/jobs", &body).await;
        let done = wait_for_job(self, &id_of(&job), 300).await;
        assert_eq!(done["state"], "succeeded", "{done}");
        done
    }

    /// Cancels job `id` (which must answer 200) and waits (up to 60 s) until it is cancelled.
    pub async fn cancel_job(&self, id: &str) -> serde_json::Value {
        let r = self.post_empty(&format!("/v1/jobs/{id}/cancel")).await;
        assert_eq!(r.status(), 200);
        let job = wait_for_job(self, id, 60).await;
        assert_eq!(job["state"], "cancelled", "{job}");
        job
    }

    /// How many jobs `GET /v1/jobs` lists (up to 200).
    pub async fn job_count(&self) -> usize {
        let v = self.get_json("/v1/jobs?limit=200").await;
        v["items"].as_array().map(|a| a.len()).unwrap_or(0)
    }

    /// Downloads model `id`'s checkpoint (which must answer 200) and unpacks it into a temporary
    /// directory, where `operators::load_checkpoint` can read it.
    pub async fn checkpoint_dir(&self, id: &str) -> tempfile::TempDir {
        use std::io::Read;
        let r = self.get(&format!("/v1/models/{id}/checkpoint")).await;
        assert_eq!(r.status(), 200, "checkpoint of {id}");
        let bytes = r.bytes().await.unwrap();
        let dir = tempfile::tempdir().unwrap();
        let mut archive = zip::ZipArchive::new(std::io::Cursor::new(&bytes[..])).unwrap();
        for i in 0..archive.len() {
            let mut f = archive.by_index(i).unwrap();
            let mut out = Vec::new();
            f.read_to_end(&mut out).unwrap();
            std::fs::write(dir.path().join(f.name()), out).unwrap();
        }
        dir
    }
}

/// The `id` of a created or submitted thing as the server answered it.
pub fn id_of(v: &serde_json::Value) -> String {
    v["id"]
        .as_str()
        .unwrap_or_else(|| panic!("no id in {v}"))
        .to_string()
}

/// The largest absolute difference between `a` and `b`, element by element.
pub fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max)
}

/// The model a finished training job registered first.
pub fn model_of(done: &serde_json::Value) -> String {
    done["result"]["trials"][0]["model_id"]
        .as_str()
        .expect("model id")
        .to_string()
}

/// A valid NPZ dataset of `n` zero-IC records of `nt` steps at dt = 0.2 s holding heave, with a
/// 60/20/20 split; values are seeded noise (enough to train on, not physics).
pub fn sample_npz(n: usize, nt: usize, seed: u64) -> Vec<u8> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut rec =
        |scale: f32| -> Vec<f32> { (0..n * nt).map(|_| rng.gen_range(-scale..scale)).collect() };
    let eta = rec(3.0);
    let heave = rec(1.0);
    let ds = seakeep::dataset::Dataset {
        t: (0..nt).map(|i| i as f64 * 0.2).collect(),
        eta,
        responses: [(seakeep::dataset::Response::Heave, heave)]
            .into_iter()
            .collect(),
        ic: vec![0.0; n * 6],
        hs: vec![3.5; n],
        tz: vec![8.5; n],
        seed: (0..n as i64).collect(),
        split: Some((0..n).map(|i| [0u8, 0, 0, 1, 2][i % 5]).collect()),
    };
    seakeep::dataset::to_bytes(&ds, seakeep::dataset::Format::Npz).expect("sample dataset")
}

impl TestApp {
    /// Uploads `bytes` as a dataset named `name`; returns its id.
    pub async fn upload(&self, bytes: Vec<u8>, name: &str) -> String {
        let r = self
            .post_bytes(&format!("/v1/datasets?name={name}"), bytes)
            .await;
        assert_eq!(r.status(), 201, "upload refused");
        let v: serde_json::Value = r.json().await.expect("dataset");
        v["id"].as_str().expect("dataset id").to_string()
    }

    /// The stored file of dataset `id` (`GET /v1/datasets/{id}/download`).
    pub async fn download_dataset(&self, id: &str) -> bytes::Bytes {
        let r = self
            .client
            .get(self.url(&format!("/v1/datasets/{id}/download")))
            .send()
            .await
            .expect("download");
        assert_eq!(r.status(), 200, "download refused");
        r.bytes().await.expect("dataset bytes")
    }

    /// Files (not directories) anywhere under the data directory, relative to it, sorted.
    pub fn files(&self) -> Vec<String> {
        files_under(self.dir.path())
    }
}

/// Files anywhere under `root`, relative to it, sorted; the SQLite files and the lock excluded.
pub fn files_under(root: &std::path::Path) -> Vec<String> {
    fn walk(root: &std::path::Path, dir: &std::path::Path, out: &mut Vec<String>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(root, &p, out);
            } else {
                let rel = p.strip_prefix(root).unwrap().to_string_lossy().into_owned();
                if !rel.starts_with("seakeep.") {
                    out.push(rel);
                }
            }
        }
    }
    let mut out = Vec::new();
    walk(root, root, &mut out);
    out.sort();
    out
}

/// The steps of a metric history as `GET /v1/runs/{id}/metrics` answers it, in order.
pub fn metric_steps(m: &serde_json::Value) -> Vec<i64> {
    m["metrics"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["step"].as_i64().unwrap())
        .collect()
}

/// Run `run`'s `train_loss` history as `store` holds it: (step, wall clock in ms), in order.
pub async fn train_loss_steps(store: &seakeep::store::Store, run: &str) -> Vec<(i64, i64)> {
    store
        .metric_history(run, Some("train_loss"), None, 10_000)
        .await
        .unwrap()
        .iter()
        .map(|p| (p.step, p.wall_ms))
        .collect()
}

/// Runs the `seakeep` binary with `args`, whatever its exit status.
pub fn seakeep(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_seakeep"))
        .args(args)
        .output()
        .expect("run seakeep")
}

/// `seakeep`, which must exit 0 (the arguments and the stderr shown when it does not).
pub fn seakeep_ok(args: &[&str]) -> std::process::Output {
    let out = seakeep(args);
    assert!(
        out.status.success(),
        "seakeep {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `seakeep train --threads 1` of a small FNO for heave on `data` for `epochs`, with `extra`
/// arguments, written to `out`; it must succeed.
pub fn train_small_heave_fno(
    data: &str,
    epochs: &str,
    extra: &[&str],
    out: &str,
) -> std::process::Output {
    let args = [
        "train",
        "--threads",
        "1",
        "--data",
        data,
        "--response",
        "heave",
        "--model",
        "fno",
        "--preset",
        "small",
        "--epochs",
        epochs,
        "--out",
        out,
    ];
    seakeep_ok(&[&args[..], extra].concat())
}
