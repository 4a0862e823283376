//! `seakeep plot` against real inputs: a server's store (read while the server runs) and a checkpoint
//! written by `seakeep train`. The SVGs must carry the data: one point per epoch on each loss curve, and
//! a prediction that matches `seakeep predict`'s own numbers.
mod common;

use common::{seakeep, seakeep_ok, spawn_app, train_small_heave_fno, wait_for_job};
use serde_json::{json, Value};

/// Point lists of the SVG's polylines, in document order.
fn polylines(svg: &str) -> Vec<Vec<(f64, f64)>> {
    svg.split("<polyline")
        .skip(1)
        .map(|p| {
            let pts = p
                .split("points=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap();
            pts.split_whitespace()
                .map(|xy| {
                    let (x, y) = xy.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect()
        })
        .collect()
}

#[tokio::test]
async fn loss_curves_of_runs_in_a_live_store() {
    let app = spawn_app().await;
    let r = app
        .post_json(
            "/v1/datasets/generate",
            &json!({"sea_states": [{"hs": 3.5, "tz": 8.5, "count": 12}], "seed": 3,
                    "split": {"validation": 0.25, "test": 0.25}}),
        )
        .await;
    let v: Value = r.json().await.unwrap();
    let dataset_id = v["dataset_id"].as_str().unwrap().to_string();
    wait_for_job(&app, v["job"]["id"].as_str().unwrap(), 120).await;
    let mut runs = Vec::new();
    for (kind, epochs) in [("fno", 4), ("gru", 3)] {
        let r = app
            .post_json(
                "/v1/jobs",
                &json!({"dataset_id": dataset_id, "response": "pitch", "model": kind,
                        "preset": "small", "epochs": epochs}),
            )
            .await;
        let job: Value = r.json().await.unwrap();
        let done = wait_for_job(&app, job["id"].as_str().unwrap(), 300).await;
        assert_eq!(done["state"], "succeeded", "{done}");
        runs.push((
            done["result"]["trials"][0]["run_id"]
                .as_str()
                .unwrap()
                .to_string(),
            epochs,
        ));
    }
    let dir = app.dir.path().to_str().unwrap().to_string();
    let out = app.dir.path().join("loss.svg");
    let out_s = out.to_str().unwrap();
    seakeep_ok(&[
        "plot",
        "loss",
        "--data-dir",
        &dir,
        "--run",
        &runs[0].0,
        "--run",
        &runs[1].0,
        "--out",
        out_s,
    ]);
    let svg = std::fs::read_to_string(&out).unwrap();
    let lines = polylines(&svg);
    // per run: validation then training curve, one point per epoch
    assert_eq!(lines.len(), 4, "{svg}");
    for (k, (_, epochs)) in runs.iter().enumerate() {
        assert_eq!(lines[2 * k].len(), *epochs);
        assert_eq!(lines[2 * k + 1].len(), *epochs);
    }
    assert!(svg.contains("fno pitch") && svg.contains("gru pitch"));

    // An unknown run is a clear error, not an empty figure.
    let bad = seakeep(&[
        "plot",
        "loss",
        "--data-dir",
        &dir,
        "--run",
        "nope",
        "--out",
        out_s,
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("no run with id 'nope'"));
}

#[test]
fn checkpoint_history_and_prediction_against_truth() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("d.npz");
    let ckpt = dir.path().join("ckpt");
    let p = |x: &std::path::Path| x.to_str().unwrap().to_string();
    seakeep_ok(&[
        "simulate",
        "--hs",
        "3.5",
        "--tz",
        "8.5",
        "--samples",
        "8",
        "--seed",
        "2",
        "--out",
        &p(&data),
    ]);
    train_small_heave_fno(&p(&data), "5", &[], &p(&ckpt));
    let loss = dir.path().join("loss.svg");
    seakeep_ok(&["plot", "loss", "--history", &p(&ckpt), "--out", &p(&loss)]);
    let lines = polylines(&std::fs::read_to_string(&loss).unwrap());
    assert_eq!(lines.len(), 2);
    assert!(lines.iter().all(|l| l.len() == 5));

    let fig = dir.path().join("pred.svg");
    let plot_prediction = |record: &str| {
        seakeep(&[
            "plot",
            "prediction",
            "--model",
            &p(&ckpt),
            "--data",
            &p(&data),
            "--record",
            record,
            "--out",
            &p(&fig),
        ])
    };
    let ok = plot_prediction("3");
    assert!(
        ok.status.success(),
        "plot prediction of record 3: {}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let svg = std::fs::read_to_string(&fig).unwrap();
    let lines = polylines(&svg);
    // truth, prediction, error; 1000 points each
    assert_eq!(lines.len(), 3, "{svg}");
    assert!(lines.iter().all(|l| l.len() == 1000));
    // The title's MSE is that of the model's own prediction of the record, computed here through the
    // library.
    let ds = seakeep::dataset::read_path(&data).unwrap();
    let model = seakeep::operators::load_checkpoint(&ckpt).unwrap();
    let predicted = seakeep::operators::predict(&model, ds.row(&ds.eta, 3), 1, None).unwrap();
    let truth = ds.row(&ds.responses[&seakeep::dataset::Response::Heave], 3);
    let mse: f64 = predicted
        .iter()
        .zip(truth)
        .map(|(a, b)| ((a - b) as f64).powi(2))
        .sum::<f64>()
        / truth.len() as f64;
    assert!(
        svg.contains(&format!("MSE {mse:.3e}")),
        "MSE {mse:.3e} not in the title"
    );

    let bad = plot_prediction("99");
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("has 8 records; no record 99"));
}
