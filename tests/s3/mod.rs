//! A real S3-compatible server for tests: moto (`scripts/moto.sh`, a virtual environment under
//! ~/.cache/seakeep made on first use) on a free loopback port, one per call, gone with the test
//! process. Tests skip with a printed reason only where python3 or its venv module is missing.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

pub struct MotoServer {
    pub port: u16,
    child: Child,
}

impl MotoServer {
    pub fn endpoint(&self) -> String {
        format!("http://127.0.0.1:{}", self.port)
    }

    /// The AWS environment a seakeep process needs to use this server.
    pub fn env(&self) -> Vec<(&'static str, String)> {
        vec![
            ("AWS_ENDPOINT", self.endpoint()),
            ("AWS_ALLOW_HTTP", "true".into()),
            ("AWS_DEFAULT_REGION", "us-east-1".into()),
            ("AWS_ACCESS_KEY_ID", "seakeep-test".into()),
            ("AWS_SECRET_ACCESS_KEY", "seakeep-test-secret".into()),
        ]
    }

    /// Makes bucket `name` (moto takes the unsigned request of a local test).
    pub async fn create_bucket(&self, name: &str) {
        let r = reqwest::Client::new()
            .put(format!("{}/{name}", self.endpoint()))
            .send()
            .await
            .expect("create bucket");
        assert!(
            r.status().is_success(),
            "create bucket {name}: {}",
            r.status()
        );
    }
}

impl Drop for MotoServer {
    /// SIGTERM, so that the script stops moto on its way out (a SIGKILL would orphan it).
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let _ = self.child.wait();
    }
}

fn script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/moto.sh")
}

fn python_with_venv() -> bool {
    Command::new("python3")
        .args(["-c", "import venv, ensurepip"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Installs moto once per test binary (a no-op once the venv has it).
fn setup() -> Result<(), String> {
    static DONE: OnceLock<Result<(), String>> = OnceLock::new();
    DONE.get_or_init(|| {
        let out = Command::new(script())
            .arg("--setup")
            .output()
            .map_err(|e| format!("scripts/moto.sh: {e}"))?;
        if out.status.success() {
            Ok(())
        } else if !python_with_venv() {
            Err("python3 with its venv module is not installed (Debian: apt-get install python3-venv)".into())
        } else {
            panic!(
                "scripts/moto.sh --setup failed: {}",
                String::from_utf8_lossy(&out.stderr)
            )
        }
    })
    .clone()
}

/// A fresh moto server with `env` in its environment; `None` (reason printed) without python3/venv.
pub async fn start(env: &[(&str, &str)]) -> Option<MotoServer> {
    if let Err(reason) = setup() {
        eprintln!("skipping the S3 test: {reason}");
        return None;
    }
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("free port")
        .port();
    let child = Command::new(script())
        .args([
            "--serve",
            &port.to_string(),
            &std::process::id().to_string(),
        ])
        .envs(env.iter().copied())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn scripts/moto.sh --serve");
    let server = MotoServer { port, child };
    let deadline = Instant::now() + Duration::from_secs(60);
    while reqwest::get(format!("{}/moto-api/", server.endpoint()))
        .await
        .is_err()
    {
        assert!(
            Instant::now() < deadline,
            "moto did not start on port {port}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    Some(server)
}
