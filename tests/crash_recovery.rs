//! Crash safety with a real process: the server runs as a child, is killed with SIGKILL in the middle of
//! a training job, and restarted on the same data directory. The job resumes and finishes; its metric
//! history has every epoch exactly once; the store passes SQLite's integrity check.
use std::process::Command;

use serde_json::json;

mod common;

use common::child::{
    generate_dataset, get_json, heave_fno_job, post_json, sqlite_integrity, start_child, submit,
    wait_job as wait, ChildServer as Server,
};
use common::{finished, metric_steps};

async fn start(dir: &std::path::Path) -> Server {
    start_child(dir, &["--checkpoint-interval-s", "0"]).await
}

#[tokio::test]
async fn a_killed_server_resumes_its_training_job_without_losing_or_repeating_metrics() {
    let dir = tempfile::tempdir().unwrap();
    let client = reqwest::Client::new();
    let mut server = start(dir.path()).await;
    let dataset = generate_dataset(&client, &server.base).await;
    let epochs = 30;
    let job = submit(
        &client,
        &server.base,
        "/v1/jobs",
        &heave_fno_job(&dataset, epochs as u64, None),
    )
    .await;
    let id = job["id"].as_str().unwrap().to_string();

    let mut kills = 0;
    let mut first_kill_ms = 0i64;
    for _ in 0..2 {
        // Kill it once a few epochs are in, and again after the restart.
        let at = wait(&server.base, &id, 240, |j| {
            j["state"] == "succeeded" || j["progress"].as_f64().unwrap_or(0.0) > 0.05
        })
        .await;
        if at["state"] == "succeeded" {
            break;
        }
        server.kill();
        if kills == 0 {
            first_kill_ms = chrono::Utc::now().timestamp_millis();
        }
        kills += 1;
        server = start(dir.path()).await;
    }
    assert!(kills >= 1, "the job finished before any kill");
    let done = wait(&server.base, &id, 600, finished).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(done["attempts"].as_i64().unwrap(), kills + 1);
    let run = done["runs"][0]["id"].as_str().unwrap();
    let m = get_json(
        &client,
        format!("{}/v1/runs/{run}/metrics?name=train_loss", server.base),
    )
    .await;
    assert_eq!(
        metric_steps(&m),
        (1..=epochs).collect::<Vec<i64>>(),
        "every epoch once"
    );
    // Resumed, not restarted: the epochs saved before the first kill kept their first attempt's values.
    let kept = m["metrics"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["wall_ms"].as_i64().unwrap() < first_kill_ms)
        .count();
    assert!(
        kept >= 1,
        "no epoch survived the kill: the job restarted from scratch ({m})"
    );
    assert!(
        !dir.path().join("runs").join(run).exists(),
        "resume state removed after success"
    );

    // The registered model loads and predicts.
    let model = done["result"]["trials"][0]["model_id"].as_str().unwrap();
    let (status, _) = post_json(
        &client,
        format!("{}/v1/models/{model}/predict", server.base),
        &json!({"eta": vec![0.1f32; 1000]}),
    )
    .await;
    assert_eq!(status, 200);
    server.kill();

    assert_eq!(sqlite_integrity(dir.path()).await, "ok");
    let leftovers: Vec<_> = std::fs::read_dir(dir.path().join("models"))
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(".tmp-"))
        .collect();
    assert!(leftovers.is_empty());
}

#[tokio::test]
async fn a_second_server_on_the_same_data_directory_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut first = start(dir.path()).await;
    let out = Command::new(env!("CARGO_BIN_EXE_seakeep"))
        .args(["serve", "--bind", "127.0.0.1:0", "--data-dir"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("another seakeep server is using the data directory"),
        "{err}"
    );
    first.kill();
}
