//! Ensembles: a training job's trials served as one response of a platform. Every prediction form
//! (predict, OIP, stream) carries the mean and the spread, recomputed here from each member model's own
//! prediction; the ±2σ band's coverage of held-out truth is measured by the calibration route and
//! recomputed here.
mod common;

use common::twin::{
    assert_close, create_platform, floats, four_response_npz, model_predict, output_names,
    train_job,
};
use common::{spawn_app, TestApp};
use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};

const NT: usize = 32;

fn mean_std(members: &[Vec<f32>]) -> (Vec<f32>, Vec<f32>) {
    let k = members.len() as f64;
    let len = members[0].len();
    let mut mean = vec![0.0f32; len];
    let mut std = vec![0.0f32; len];
    for i in 0..len {
        let m = members.iter().map(|v| v[i] as f64).sum::<f64>() / k;
        let var = members
            .iter()
            .map(|v| (v[i] as f64 - m).powi(2))
            .sum::<f64>()
            / (k - 1.0);
        mean[i] = m as f32;
        std[i] = var.sqrt() as f32;
    }
    (mean, std)
}

/// Each member model's own prediction of `eta` (one record), in the order of `ids`.
async fn member_predictions(app: &TestApp, ids: &[String], eta: &Value) -> Vec<Vec<f32>> {
    let mut members = Vec::new();
    for id in ids {
        members.push(model_predict(app, id, json!({ "eta": eta })).await);
    }
    members
}

#[tokio::test]
async fn a_jobs_trials_form_an_ensemble_with_a_measured_band() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(25, NT, false, 21), "twin")
        .await;
    let job = train_job(&app, &ds, "heave", "fno", 3).await;
    let ids: Vec<String> = job["result"]["trials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t["model_id"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(ids.len(), 3);
    let p = create_platform(
        &app,
        json!({"name": "ens", "models": {"heave": {"job_id": job["id"]}}}),
    )
    .await;
    let pid = p["id"].as_str().unwrap().to_string();
    assert_eq!(p["responses"]["heave"]["ensemble"], true);
    assert_eq!(p["responses"]["heave"]["model_ids"], json!(ids));

    let eta: Vec<f32> = (0..NT).map(|i| (i as f32 * 0.4).sin()).collect();
    let (mean, std) = mean_std(&member_predictions(&app, &ids, &json!(eta)).await);
    assert!(
        std.iter().any(|s| *s > 0.0),
        "three trials of different seeds disagree somewhere"
    );
    let out = app
        .post_for_json(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": eta}),
        )
        .await;
    let h = &out["responses"]["heave"];
    assert_close(&floats(&h["prediction"]), &mean, "mean");
    assert_close(&floats(&h["std"]), &std, "std");
    let lower: Vec<f32> = mean.iter().zip(&std).map(|(m, s)| m - 2.0 * s).collect();
    let upper: Vec<f32> = mean.iter().zip(&std).map(|(m, s)| m + 2.0 * s).collect();
    assert_close(&floats(&h["lower"]), &lower, "lower");
    assert_close(&floats(&h["upper"]), &upper, "upper");

    // OIP: the spread is an output of its own.
    let infer = app
        .post_for_json(
            "/v2/models/ens/infer",
            &json!({"inputs": [{"name": "eta", "shape": [1, NT], "datatype": "FP32", "data": eta}]}),
        )
        .await;
    assert_eq!(output_names(&infer), ["heave", "heave_std"]);
    assert_close(&floats(&infer["outputs"][1]["data"]), &std, "OIP std");

    // The stream: a chunk's answer carries the spread of its window's last samples.
    let url = format!("ws://{}/v1/platforms/{pid}/stream?chunk=4", app.addr);
    let (mut ws, _) = tokio_tungstenite::connect_async(url).await.unwrap();
    ws.next().await.unwrap().unwrap();
    ws.send(tokio_tungstenite::tungstenite::Message::Text(
        json!({"eta": &eta[..4]}).to_string().into(),
    ))
    .await
    .unwrap();
    let a: Value =
        serde_json::from_str(ws.next().await.unwrap().unwrap().to_text().unwrap()).unwrap();
    let window: Vec<f32> = std::iter::repeat_n(0.0, NT - 4)
        .chain(eta[..4].iter().copied())
        .collect();
    let (_, wstd) = mean_std(&member_predictions(&app, &ids, &json!(window)).await);
    assert_close(
        &floats(&a["responses"]["heave"]["std"]),
        &wstd[NT - 4..],
        "stream std",
    );

    // Calibration: the coverage of the test records' truth by the band, recomputed here.
    let c = app
        .post_ok(
            &format!("/v1/platforms/{pid}/calibration"),
            &json!({"dataset_id": ds, "split": "test"}),
        )
        .await;
    let test: Vec<usize> = (0..25).filter(|i| i % 5 == 4).collect();
    assert_eq!(c["records"], test.len());
    let (mut inside, mut points) = (0usize, 0usize);
    for i in &test {
        let rec = app
            .get_json(&format!("/v1/datasets/{ds}/records/{i}"))
            .await;
        let truth = floats(&rec["responses"]["heave"]);
        let (mean, std) = mean_std(&member_predictions(&app, &ids, &rec["eta"]).await);
        inside += (0..NT)
            .filter(|&k| (truth[k] - mean[k]).abs() <= 2.0 * std[k])
            .count();
        points += NT;
    }
    let cal = &c["responses"]["heave"];
    assert_eq!(cal["points"], points);
    assert_eq!(cal["members"], 3);
    let got = cal["coverage_2sigma"].as_f64().unwrap();
    let mine = inside as f64 / points as f64;
    // Points on the band's edge may fall either way with the float rounding of a batched prediction.
    assert!(
        (got - mine).abs() <= 3.0 / points as f64,
        "coverage {got} vs {mine}"
    );
    assert!((cal["nominal_2sigma"].as_f64().unwrap() - 0.9545).abs() < 1e-4);

    // A dataset of another record length is refused by name.
    let other = app
        .upload(four_response_npz(10, 16, false, 22), "short")
        .await;
    let r = app
        .post_json(
            &format!("/v1/platforms/{pid}/calibration"),
            &json!({"dataset_id": other}),
        )
        .await;
    let m = common::expect_error(r, 422, "invalid_input").await;
    assert!(m.contains("16 points"), "{m}");
}
