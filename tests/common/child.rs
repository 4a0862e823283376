//! The server as a child process (`seakeep serve` on a free loopback port over a given data directory),
//! for the tests that kill it with SIGKILL or read its memory. Dropping the handle kills the child, so a
//! failing assertion never leaves a server running.
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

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
    let child = Command::new(env!("CARGO_BIN_EXE_seakeep"))
        .args([
            "serve",
            "--bind",
            &format!("127.0.0.1:{port}"),
            "--data-dir",
        ])
        .arg(dir)
        .args(["--threads", "1"])
        .args(extra)
        .envs(env.iter().map(|(k, v)| (*k, v.as_str())))
        .env("RUST_LOG", "error")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn seakeep serve");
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
pub async fn get_json(url: String) -> serde_json::Value {
    reqwest::get(url).await.unwrap().json().await.unwrap()
}

/// Polls `GET /v1/jobs/{job}` every 50 ms until `pred` holds, failing after `timeout_s` seconds.
pub async fn wait_job(
    base: &str,
    job: &str,
    timeout_s: u64,
    pred: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let deadline = Instant::now() + Duration::from_secs(timeout_s);
    loop {
        let j = get_json(format!("{base}/v1/jobs/{job}")).await;
        if pred(&j) {
            return j;
        }
        assert!(Instant::now() < deadline, "job not as expected: {j}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
