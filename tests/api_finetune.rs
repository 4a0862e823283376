//! Fine-tuning over HTTP (`from_model` on `POST /v1/jobs`): a job starts from a registered model's
//! weights on another dataset, with its normaliser kept or refitted; the new model names its parent;
//! a request that does not fit the parent (kind, response, record length, initial conditions) or names
//! no model is refused with the mismatch named, and nothing is enqueued.
mod common;

use common::twin::{floats, four_response_npz, train};
use common::{expect_error, max_abs_diff, model_of, spawn_app, TestApp};
use serde_json::{json, Value};

const NT: usize = 64;

/// The `model.json` of a model's downloaded checkpoint.
async fn checkpoint_meta(app: &TestApp, id: &str) -> Value {
    let dir = app.checkpoint_dir(id).await;
    let text =
        std::fs::read_to_string(dir.path().join("model.json")).expect("model.json in the zip");
    serde_json::from_str(&text).unwrap()
}

async fn predict(app: &TestApp, id: &str, eta: &[f32]) -> Vec<f32> {
    let v = app
        .post_ok(&format!("/v1/models/{id}/predict"), &json!({"eta": eta}))
        .await;
    floats(&v["prediction"])
}

#[tokio::test]
async fn finetuning_starts_from_the_parent_and_names_it() {
    let app = spawn_app().await;
    let base = app
        .upload(four_response_npz(30, NT, false, 1), "base")
        .await;
    // another draw of the same kind of data: other records, other normaliser statistics
    let other = app
        .upload(four_response_npz(30, NT, false, 2), "other")
        .await;
    let parent = train(&app, &base, "heave", "fno").await;

    // One epoch at a negligible learning rate: the fine-tuned model is its parent to float rounding,
    // which a fresh initialisation is not (it predicts about nothing before training).
    let done = app
        .run_job(
            json!({"dataset_id": other, "response": "heave", "from_model": parent,
                   "normalizer": "keep", "preset": "small", "epochs": 1, "learning_rate": 1e-12}),
        )
        .await;
    let trial = &done["result"]["trials"][0];
    let child = trial["model_id"].as_str().unwrap().to_string();
    let eta: Vec<f32> = (0..NT).map(|i| (0.3 * i as f32).sin() * 1.5).collect();
    let (p, c) = (
        predict(&app, &parent, &eta).await,
        predict(&app, &child, &eta).await,
    );
    let scale = p.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let worst = max_abs_diff(&p, &c);
    assert!(scale > 0.05, "the parent predicts something: {scale}");
    assert!(
        worst <= 1e-4 * scale,
        "fine-tuned at lr 1e-12 differs from its parent by {worst} (scale {scale})"
    );
    // lineage, in the model and in its run
    let m: Value = app.get_json(&format!("/v1/models/{child}")).await;
    assert_eq!(
        m["metrics"]["from_model"]["model_id"],
        parent.as_str(),
        "{m}"
    );
    assert_eq!(m["metrics"]["from_model"]["normalizer"], "keep");
    let run: Value = app
        .get_json(&format!("/v1/runs/{}", trial["run_id"].as_str().unwrap()))
        .await;
    assert_eq!(
        run["params"]["from_model"]["model_id"],
        parent.as_str(),
        "{run}"
    );
    // the kept normaliser is the parent's; a refitted one is the new dataset's
    let (pm, cm) = (
        checkpoint_meta(&app, &parent).await,
        checkpoint_meta(&app, &child).await,
    );
    assert_eq!(pm["normalizer"], cm["normalizer"]);
    assert_eq!(pm["spec"], cm["spec"]);
    let refit = app
        .run_job(
            json!({"dataset_id": other, "response": "heave", "from_model": parent,
                   "normalizer": "refit", "preset": "small", "epochs": 1}),
        )
        .await;
    let refit_id = model_of(&refit);
    let rm = checkpoint_meta(&app, &refit_id).await;
    assert_ne!(pm["normalizer"]["eta"], rm["normalizer"]["eta"]);
    let m: Value = app.get_json(&format!("/v1/models/{refit_id}")).await;
    assert_eq!(m["metrics"]["from_model"]["normalizer"], "refit", "{m}");
}

#[tokio::test]
async fn finetuning_requests_that_do_not_fit_the_parent_are_refused() {
    let app = spawn_app().await;
    let base = app
        .upload(four_response_npz(20, NT, false, 1), "base")
        .await;
    let short = app
        .upload(four_response_npz(20, 32, false, 2), "short")
        .await;
    let varying = app
        .upload(four_response_npz(20, NT, true, 3), "varying")
        .await;
    let parent = train(&app, &base, "heave", "fno").await;
    let before = app.job_count().await;
    let cases = [
        (
            json!({"dataset_id": base, "response": "heave", "from_model": "no-such-model"}),
            "names no model",
        ),
        (
            json!({"dataset_id": base, "response": "heave", "from_model": parent, "model": "gru"}),
            "is a fno model",
        ),
        (
            json!({"dataset_id": base, "response": "pitch", "from_model": parent}),
            "predicts heave, not pitch",
        ),
        (
            json!({"dataset_id": short, "response": "heave", "from_model": parent}),
            "records of 64 points but the dataset's have 32",
        ),
        (
            json!({"dataset_id": varying, "response": "heave", "from_model": parent}),
            "trained with zero initial conditions but the dataset has varying",
        ),
        (
            json!({"dataset_id": base, "response": "heave", "model": "fno", "normalizer": "keep"}),
            "only with from_model",
        ),
        (
            json!({"dataset_id": base, "response": "heave", "from_model": parent, "normalizer": "rescale"}),
            "normalizer",
        ),
        (
            json!({"dataset_id": base, "response": "heave", "from_model": parent,
                   "spec": {"kind": "gru", "nt": NT, "initial_conditions": false,
                            "hidden": 8, "layers": 1}}),
            "from_model",
        ),
    ];
    for (body, expected) in cases {
        let r = app.post_json("/v1/jobs", &body).await;
        let msg = expect_error(r, 422, "invalid_input").await;
        assert!(msg.contains(expected), "{body}: {msg}");
    }
    assert_eq!(
        app.job_count().await,
        before,
        "a refused request enqueued a job"
    );
}
