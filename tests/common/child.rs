//! The server as a child process (`seakeep serve` on a free loopback port over a given data directory),
//! for the tests that kill it with SIGKILL or read its memory. Dropping the handle kills the child, so a
//! failing assertion never leaves a server running.
use std::ffi::OsStr;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::{json, Value};

pub struct ChildServer {
    pub child: Child,
    pub base: String,
    pub port: u16,
}

impl Drop for ChildServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl ChildServer {
    /// Kills the server with SIGKILL and reaps it: a crash, as far as the server can tell.
    pub fn kill(&mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }
}

/// A `seakeep worker` process; killed when dropped so a failing assertion leaves none behind.
pub struct Worker(pub Child);

impl Drop for Worker {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Worker {
    /// Kills the worker with SIGKILL and reaps it.
    pub fn kill(&mut self) {
        self.0.kill().unwrap();
        self.0.wait().unwrap();
    }
}

/// Starts `seakeep worker --store <store> --artifacts <artifacts> --workers 1 --threads 1 --lease-s 3
/// --checkpoint-interval-s 0 <extra>` with `env` added to its environment.
pub fn start_worker(
    store: &str,
    artifacts: impl AsRef<OsStr>,
    extra: &[&OsStr],
    env: &[(&str, String)],
) -> Worker {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_seakeep"));
    cmd.args(["worker", "--store", store, "--artifacts"])
        .arg(artifacts)
        .args(extra)
        .args(["--workers", "1", "--threads", "1", "--lease-s", "3"])
        .args(["--checkpoint-interval-s", "0"]);
    Worker(spawn_quiet(cmd, env, "spawn seakeep worker"))
}

/// Spawns `cmd` with `env` added, logging errors only, its output discarded.
fn spawn_quiet(mut cmd: Command, env: &[(&str, String)], what: &str) -> Child {
    cmd.envs(env.iter().map(|(k, v)| (*k, v.as_str())))
        .env("RUST_LOG", "error")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect(what)
}

pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A numeric knob from the environment (suite lengths), or `default`.
pub fn env_or(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Starts `seakeep serve --threads 1 <extra>` on `dir` and waits (up to 60 s) until `/readyz` answers.
pub async fn start_child(dir: &std::path::Path, extra: &[&str]) -> ChildServer {
    start_child_with_env(dir, extra, &[]).await
}

/// `start_child` with extra environment variables for the child (e.g. an object store's endpoint).
pub async fn start_child_with_env(
    dir: &std::path::Path,
    extra: &[&str],
    env: &[(&str, String)],
) -> ChildServer {
    let port = free_port();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_seakeep"));
    cmd.args([
        "serve",
        "--bind",
        &format!("127.0.0.1:{port}"),
        "--data-dir",
    ])
    .arg(dir)
    .args(["--threads", "1"])
    .args(extra);
    let child = spawn_quiet(cmd, env, "spawn seakeep serve");
    let base = format!("http://127.0.0.1:{port}");
    let deadline = Instant::now() + Duration::from_secs(60);
    while reqwest::get(format!("{base}/readyz"))
        .await
        .map(|r| r.status() != 200)
        .unwrap_or(true)
    {
        assert!(Instant::now() < deadline, "server did not become ready");
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    ChildServer { child, base, port }
}

/// `GET url` as JSON (panics on a transport error or a body that is not JSON).
pub async fn get_json(c: &reqwest::Client, url: String) -> Value {
    c.get(url).send().await.unwrap().json().await.unwrap()
}

/// `POST url` with `body` as JSON: the status and the body as JSON (`Null` where it is not JSON).
pub async fn post_json(c: &reqwest::Client, url: String, body: &Value) -> (u16, Value) {
    let r = c.post(url).json(body).send().await.unwrap();
    let status = r.status().as_u16();
    (status, r.json().await.unwrap_or(Value::Null))
}

/// `DELETE url`: the status.
pub async fn delete(c: &reqwest::Client, url: String) -> u16 {
    c.delete(url).send().await.unwrap().status().as_u16()
}

/// `POST {base}{path}` with `body`, which the server must accept (202); returns its answer.
pub async fn submit(c: &reqwest::Client, base: &str, path: &str, body: &Value) -> Value {
    let (status, answer) = post_json(c, format!("{base}{path}"), body).await;
    assert_eq!(status, 202, "POST {path} {body} not accepted: {answer}");
    answer
}

/// The body of a job training a small FNO for heave on `dataset` for `epochs`, with `seed` when given.
pub fn heave_fno_job(dataset: &str, epochs: u64, seed: Option<u64>) -> Value {
    let mut body = json!({"dataset_id": dataset, "response": "heave", "model": "fno",
                          "preset": "small", "epochs": epochs});
    if let Some(seed) = seed {
        body["seed"] = json!(seed);
    }
    body
}

/// Uploads `bytes` as a dataset named `name` to the server at `base`; returns its id.
pub async fn upload(c: &reqwest::Client, base: &str, name: &str, bytes: Vec<u8>) -> String {
    let r = c
        .post(format!("{base}/v1/datasets?name={name}"))
        .body(bytes)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201, "upload {name} refused");
    r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string()
}

/// Generates the small dataset the multi-process tests train on (12 records at Hs 4.5 m, Tz 9.5 s,
/// seed 2) on the server at `base`, waits (up to 120 s) until it succeeded, and returns its id.
pub async fn generate_dataset(c: &reqwest::Client, base: &str) -> String {
    let r = submit(
        c,
        base,
        "/v1/datasets/generate",
        &json!({"sea_states": [{"hs": 4.5, "tz": 9.5, "count": 12}], "seed": 2}),
    )
    .await;
    let generated = wait_job(base, r["job"]["id"].as_str().unwrap(), 120, super::finished).await;
    assert_eq!(generated["state"], "succeeded", "{generated}");
    r["dataset_id"].as_str().unwrap().to_string()
}

/// Polls `GET /v1/jobs/{job}` every 50 ms until `pred` holds, failing after `timeout_s` seconds.
pub async fn wait_job(
    base: &str,
    job: &str,
    timeout_s: u64,
    pred: impl Fn(&Value) -> bool,
) -> Value {
    let c = reqwest::Client::new();
    let deadline = Instant::now() + Duration::from_secs(timeout_s);
    loop {
        let j = get_json(&c, format!("{base}/v1/jobs/{job}")).await;
        if pred(&j) {
            return j;
        }
        assert!(
            Instant::now() < deadline,
            "job {job} not as expected after {timeout_s} s: {j}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// SQLite's `PRAGMA integrity_check` of the (stopped) server's store in `dir`: "ok" when it is sound.
pub async fn sqlite_integrity(dir: &std::path::Path) -> String {
    let store = seakeep::store::Store::open(dir).await.unwrap();
    let check: String = sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_one(store.sqlite_pool().expect("a SQLite store"))
        .await
        .unwrap();
    store.close().await;
    check
}
