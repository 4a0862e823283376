//! `seakeep stream` itself: the binary replays a record to a live server's platform over a WebSocket
//! and prints, per response, the RMSE and relative L2 against the record's truth. The printed errors
//! are checked against an independent reckoning: the models' own predictions (over HTTP) of each
//! window the stream ends a chunk with, against the same truth. A platform that does not exist or a
//! record out of range makes the command fail with the reason.
mod common;

use std::process::Command;

use common::spawn_app;
use common::twin::{four_response_npz, model_predict, platform_of, window};
use serde_json::{json, Value};

const NT: usize = 64;
/// The stream's default chunk: one second of samples at dt 0.2 s.
const CHUNK: usize = 5;

/// Runs `seakeep stream ARGS` to its end, off the async runtime (the server runs on it).
async fn seakeep_stream(args: Vec<String>) -> std::process::Output {
    tokio::task::spawn_blocking(move || {
        Command::new(env!("CARGO_BIN_EXE_seakeep"))
            .arg("stream")
            .args(&args)
            .output()
            .expect("run seakeep stream")
    })
    .await
    .unwrap()
}

#[tokio::test]
async fn seakeep_stream_prints_the_error_against_the_records_truth() {
    let app = spawn_app().await;
    let bytes = four_response_npz(20, NT, false, 9);
    let file = app.dir.path().join("replay.npz");
    std::fs::write(&file, &bytes).unwrap();
    let dataset_id = app.upload(bytes.clone(), "replay").await;
    let (pid, models) = platform_of(&app, &dataset_id, &["heave", "tension"], "fno").await;

    let server = format!("http://{}", app.addr);
    let input = file.to_str().unwrap().to_string();
    let base_args = [
        "--input",
        input.as_str(),
        "--server",
        server.as_str(),
        "--speed",
        "0",
    ]
    .map(String::from)
    .to_vec();
    let with = |extra: &[&str]| {
        let mut a = base_args.clone();
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    };
    let out = seakeep_stream(with(&["--platform", &pid])).await;
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "seakeep stream failed: {stderr}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let summary: Value =
        serde_json::from_str(stdout.lines().last().expect("a summary line")).expect("JSON summary");
    // the record lasts 64 samples: 12 whole chunks of 5
    let chunks = NT / CHUNK;
    assert_eq!(summary["chunks_sent"], chunks, "{summary}");
    assert_eq!(summary["chunks_answered"], chunks, "{summary}");
    assert_eq!(summary["errors"], 0, "{summary}");
    assert!(stderr.contains("relative L2"), "{stderr}");

    // The reckoning: the first test record (index 4 of the 0,0,0,1,2 split pattern), each chunk's
    // samples the last of the models' prediction of the window ending with it.
    let ds = seakeep::dataset::read_bytes(&bytes, seakeep::dataset::Format::Npz).unwrap();
    let record = 4;
    let eta = &ds.eta[record * NT..(record + 1) * NT];
    for (name, model) in &models {
        let response = seakeep::dataset::Response::parse(name).unwrap();
        let truth = &ds.responses[&response][record * NT..(record + 1) * NT];
        let (mut se, mut norm) = (0.0f64, 0.0f64);
        for k in 0..chunks {
            let end = (k + 1) * CHUNK;
            let p = model_predict(&app, model, json!({"eta": window(eta, end, NT)})).await;
            for j in 0..CHUNK {
                let (pred, true_value) = (p[NT - CHUNK + j] as f64, truth[end - CHUNK + j] as f64);
                se += (pred - true_value).powi(2);
                norm += true_value.powi(2);
            }
        }
        let n = (chunks * CHUNK) as f64;
        let printed = &summary["error_against_truth"][name];
        assert_eq!(printed["samples"], chunks * CHUNK, "{summary}");
        for (what, expected) in [("rmse", (se / n).sqrt()), ("rel_l2", (se / norm).sqrt())] {
            let got = printed[what].as_f64().expect("a number");
            assert!(
                (got - expected).abs() <= 1e-4 * expected.abs().max(1e-6),
                "{name} {what}: printed {got}, reckoned {expected}"
            );
        }
        assert!(
            stderr.contains(&format!("{name:>8}: rmse {:.4}", (se / n).sqrt())),
            "{stderr}"
        );
    }

    // failures: an unknown platform, a record the file does not hold
    let out = seakeep_stream(with(&["--platform", "no-such-platform"])).await;
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("connecting to") || e.contains("404"), "{e}");
    let out = seakeep_stream(with(&["--platform", &pid, "--record", "99"])).await;
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("--record 99") && e.contains("holds 20 records"),
        "{e}"
    );
}
