//! Multi-response models over HTTP: a training job for several `responses` trains one network and
//! registers one model that answers for all of them, with each response's test metrics (checked
//! against the metrics recomputed from the model's own predictions of the test records); its
//! predictions (v1 and the Open Inference Protocol) give every response, sliced as the checkpoint's
//! own `operators::predict` lays them out; fine-tuning it works; every request that cannot work is
//! refused with a 422 naming the problem before anything is enqueued.
mod common;

use common::twin::{assert_close, floats, four_response_npz, output_names, train, train_multi};
use common::{expect_error, model_of, sample_npz, spawn_app, TestApp};
use seakeep::dataset::{Dataset, Format, Response};
use serde_json::{json, Value};

const NT: usize = 64;
const N: usize = 30;

/// `POST /v1/models/{id}/predict` of a multi-response model: its `responses` object.
async fn predict_responses(app: &TestApp, id: &str, body: Value) -> Value {
    let r = app
        .post_json(&format!("/v1/models/{id}/predict"), &body)
        .await;
    assert_eq!(r.status(), 200);
    let v: Value = r.json().await.unwrap();
    assert!(v.get("prediction").is_none(), "{v}");
    assert!(v.get("response").is_none(), "{v}");
    v["responses"].clone()
}

/// Rows of a batch prediction (`[[nt], ...]`), flattened.
fn rows(v: &Value) -> Vec<f32> {
    v.as_array()
        .expect("batch")
        .iter()
        .flat_map(floats)
        .collect()
}

fn records(ds: &Dataset, idx: &[usize], values: &[f32]) -> Vec<Vec<f32>> {
    let nt = ds.nt();
    idx.iter()
        .map(|&i| values[i * nt..(i + 1) * nt].to_vec())
        .collect()
}

/// The paper's per-record metrics (mean over records), recomputed here from plain vectors.
fn rel_l2(pred: &[Vec<f32>], truth: &[Vec<f32>], fluct: bool) -> f64 {
    let centre = |v: &[f32]| -> Vec<f64> {
        let m = if fluct {
            v.iter().map(|x| *x as f64).sum::<f64>() / v.len() as f64
        } else {
            0.0
        };
        v.iter().map(|x| *x as f64 - m).collect()
    };
    let per: Vec<f64> = pred
        .iter()
        .zip(truth)
        .map(|(p, t)| {
            let (p, t) = (centre(p), centre(t));
            let err: f64 = p.iter().zip(&t).map(|(a, b)| (a - b).powi(2)).sum();
            let norm: f64 = t.iter().map(|b| b * b).sum();
            err.sqrt() / norm.sqrt().max(1e-12)
        })
        .collect();
    per.iter().sum::<f64>() / per.len() as f64
}

fn mse(pred: &[Vec<f32>], truth: &[Vec<f32>]) -> f64 {
    let per: Vec<f64> = pred
        .iter()
        .zip(truth)
        .map(|(p, t)| {
            p.iter()
                .zip(t)
                .map(|(a, b)| (*a as f64 - *b as f64).powi(2))
                .sum::<f64>()
                / p.len() as f64
        })
        .collect();
    per.iter().sum::<f64>() / per.len() as f64
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-4 * b.abs().max(1e-2),
        "{what}: {a} against {b}"
    );
}

#[tokio::test]
async fn one_job_trains_one_network_for_several_responses_with_each_ones_metrics() {
    let app = spawn_app().await;
    let bytes = four_response_npz(N, NT, false, 1);
    let ds = app.upload(bytes.clone(), "four").await;
    let done = train_multi(&app, &ds, &["surge", "tension"], 3).await;
    let trial = &done["result"]["trials"][0];
    let id = model_of(&done);
    let test = &trial["test"];
    assert_eq!(test["responses"], json!(["surge", "tension"]));
    // the top-level metrics are the first response's
    assert_eq!(test["test_mse"], test["per_response"]["surge"]["test_mse"]);
    let summary = &done["result"]["summary"]["per_response"];
    assert_eq!(
        summary["tension"]["test_rel_l2"]["mean"],
        test["per_response"]["tension"]["test_rel_l2"]
    );

    // Each response's metrics, recomputed from the model's own predictions of the test records
    // (split 2: every fifth record) and the training records' mean curve (the trivial predictor).
    let data = seakeep::dataset::read_bytes(&bytes, Format::Npz).unwrap();
    let test_idx: Vec<usize> = (0..N).filter(|i| i % 5 == 4).collect();
    let train_idx: Vec<usize> = (0..N).filter(|i| i % 5 < 3).collect();
    let eta = records(&data, &test_idx, &data.eta);
    let predicted = predict_responses(&app, &id, json!({"eta": eta})).await;
    for (name, r) in [("surge", Response::Surge), ("tension", Response::Tension)] {
        let metrics = &test["per_response"][name];
        let truth = records(&data, &test_idx, &data.responses[&r]);
        let pred: Vec<Vec<f32>> = predicted[name]["prediction"]
            .as_array()
            .unwrap()
            .iter()
            .map(floats)
            .collect();
        let mean_curve: Vec<f32> = (0..NT)
            .map(|t| {
                train_idx
                    .iter()
                    .map(|&i| data.responses[&r][i * NT + t])
                    .sum::<f32>()
                    / train_idx.len() as f32
            })
            .collect();
        let trivial = vec![mean_curve; test_idx.len()];
        let m = mse(&pred, &truth);
        close(metrics["test_mse"].as_f64().unwrap(), m, "test_mse");
        close(
            metrics["test_rel_l2"].as_f64().unwrap(),
            rel_l2(&pred, &truth, false),
            "test_rel_l2",
        );
        close(
            metrics["test_fluct_rel_l2"].as_f64().unwrap(),
            rel_l2(&pred, &truth, true),
            "test_fluct_rel_l2",
        );
        close(
            metrics["test_skill"].as_f64().unwrap(),
            1.0 - m / mse(&trivial, &truth),
            "test_skill",
        );
    }

    // the run and the model carry the same per-response metrics
    let run = &done["runs"][0];
    assert_eq!(run["params"]["responses"], json!(["surge", "tension"]));
    assert_eq!(run["test_metrics"]["per_response"], test["per_response"]);
    let model = app.get_json(&format!("/v1/models/{id}")).await;
    assert_eq!(model["responses"], json!(["surge", "tension"]));
    assert_eq!(model["response"], "surge");
    assert_eq!(model["metrics"]["per_response"], test["per_response"]);

    // listed under every response it answers for, and only those
    for (r, listed) in [("surge", true), ("tension", true), ("heave", false)] {
        let page = app.get_json(&format!("/v1/models?response={r}")).await;
        let ids: Vec<&str> = page["items"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|m| m["id"].as_str())
            .collect();
        assert_eq!(ids.contains(&id.as_str()), listed, "?response={r}: {ids:?}");
    }

    // One record and a batch: every response with its unit; the batch's first row is the record's.
    let e0 = eta[0].clone();
    let one = predict_responses(&app, &id, json!({"eta": e0})).await;
    assert_eq!(one["surge"]["unit"], "m");
    assert_eq!(one["tension"]["unit"], "kN");
    assert_eq!(floats(&one["surge"]["prediction"]).len(), NT);
    let batch = predict_responses(&app, &id, json!({"eta": [e0, eta[1]]})).await;
    for r in ["surge", "tension"] {
        let b = rows(&batch[r]["prediction"]);
        assert_eq!(b.len(), 2 * NT);
        assert_close(&b[..NT], &floats(&one[r]["prediction"]), r);
    }

    // The checkpoint itself, loaded by the library, predicts [surge block, tension block] per record:
    // the HTTP answer is that layout sliced by response.
    let dir = app.checkpoint_dir(&id).await;
    let loaded = seakeep::operators::load_checkpoint(dir.path()).unwrap();
    assert_eq!(loaded.responses(), [Response::Surge, Response::Tension]);
    let direct = seakeep::operators::predict(&loaded, &eta[0], 1, None).unwrap();
    assert_close(&direct[..NT], &floats(&one["surge"]["prediction"]), "surge");
    assert_close(
        &direct[NT..],
        &floats(&one["tension"]["prediction"]),
        "tension",
    );

    // The Open Inference Protocol: one output per response.
    let meta = app.get_json(&format!("/v2/models/{id}")).await;
    assert_eq!(output_names(&meta), ["surge", "tension"]);
    assert_eq!(meta["outputs"][1]["shape"], json!([-1, NT]));
    let flat: Vec<f32> = eta[..2].iter().flatten().copied().collect();
    let r = app
        .post_json(
            &format!("/v2/models/{id}/infer"),
            &json!({"inputs": [{"name": "eta", "shape": [2, NT], "datatype": "FP32", "data": flat}]}),
        )
        .await;
    assert_eq!(r.status(), 200);
    let infer: Value = r.json().await.unwrap();
    for (k, r) in ["surge", "tension"].iter().enumerate() {
        let out = &infer["outputs"][k];
        assert_eq!(out["name"], *r);
        assert_eq!(out["shape"], json!([2, NT]));
        assert_close(&floats(&out["data"]), &rows(&batch[*r]["prediction"]), r);
    }
}

#[tokio::test]
async fn multi_response_requests_that_cannot_work_are_refused_before_anything_is_enqueued() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, false, 2), "four")
        .await;
    let heave_only = app.upload(sample_npz(20, NT, 1), "heave-only").await;
    let single = train(&app, &ds, "heave", "fno").await;
    let multi = model_of(&train_multi(&app, &ds, &["surge", "tension"], 1).await);
    let before = app.job_count().await;
    let fno = |extra: Value| {
        let mut body = json!({"dataset_id": ds, "model": "fno", "preset": "small", "epochs": 1});
        for (k, v) in extra.as_object().unwrap() {
            body[k] = v.clone();
        }
        body
    };
    let cases = [
        (
            json!({"dataset_id": ds, "responses": ["surge", "heave"], "model": "deeponet", "preset": "small"}),
            "fno, wno, sa-wno, gru",
        ),
        (
            fno(json!({"response": "heave", "responses": ["surge", "heave"]})),
            "not both",
        ),
        (
            fno(json!({"responses": ["surge", "heave", "surge"]})),
            "surge twice",
        ),
        (fno(json!({"responses": ["surge"]})), "two or more"),
        (fno(json!({})), "give the response"),
        (
            json!({"dataset_id": heave_only, "responses": ["heave", "tension"], "model": "fno"}),
            "no 'tension' records",
        ),
        (
            json!({"dataset_id": ds, "responses": ["surge", "heave"],
                   "spec": {"kind": "fno", "nt": NT, "outputs": 3, "width": 8, "layers": 1, "modes": 4}}),
            "spec.outputs is 3 but responses lists 2",
        ),
        (
            json!({"dataset_id": ds, "responses": ["surge", "heave"],
                   "spec": {"kind": "gru", "nt": NT, "outputs": 1, "hidden": 8, "layers": 1}}),
            "spec.outputs is 1 but responses lists 2",
        ),
        (
            json!({"dataset_id": ds, "responses": ["surge", "tension"], "from_model": single, "epochs": 1}),
            "predicts heave, not surge, tension",
        ),
        (
            json!({"dataset_id": ds, "response": "surge", "from_model": multi, "epochs": 1}),
            "predicts surge, tension, not surge (a multi-response model",
        ),
        (
            json!({"dataset_id": ds, "responses": ["tension", "surge"], "from_model": multi, "epochs": 1}),
            "not tension, surge",
        ),
    ];
    for (body, needle) in cases {
        let r = app.post_json("/v1/jobs", &body).await;
        let msg = expect_error(r, 422, "invalid_input").await;
        assert!(msg.contains(needle), "{body}: {msg}");
    }
    assert_eq!(app.job_count().await, before, "a refused job was enqueued");
}

#[tokio::test]
async fn a_multi_response_model_fine_tunes_from_its_own_weights() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, false, 3), "four")
        .await;
    let other = app
        .upload(four_response_npz(20, NT, false, 4), "other")
        .await;
    let parent = model_of(&train_multi(&app, &ds, &["heave", "pitch"], 2).await);
    // one epoch at a negligible learning rate: the child is its parent to float rounding
    let done = app
        .run_job(
            json!({"dataset_id": other, "responses": ["heave", "pitch"], "from_model": parent,
               "preset": "small", "epochs": 1, "learning_rate": 1e-12}),
        )
        .await;
    let child = model_of(&done);
    let m = app.get_json(&format!("/v1/models/{child}")).await;
    assert_eq!(m["responses"], json!(["heave", "pitch"]));
    assert_eq!(m["metrics"]["from_model"]["model_id"], parent);
    let eta: Vec<f32> = (0..NT).map(|i| (0.3 * i as f32).sin() * 1.5).collect();
    let p = predict_responses(&app, &parent, json!({"eta": eta})).await;
    let c = predict_responses(&app, &child, json!({"eta": eta})).await;
    for r in ["heave", "pitch"] {
        let (pv, cv) = (floats(&p[r]["prediction"]), floats(&c[r]["prediction"]));
        assert!(
            pv.iter().any(|v| v.abs() > 1e-3),
            "{r}: the parent predicts something"
        );
        assert_close(&cv, &pv, r);
    }
}
