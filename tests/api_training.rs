//! The whole path over HTTP: generate a dataset, train two kinds, find both models with their metrics,
//! predict (v1 and the Open Inference Protocol) and compare with the library's prediction from the
//! downloaded checkpoint; cancel a training job; refuse bad jobs and bad prediction inputs.
mod common;

use common::{
    expect_error, id_of, max_abs_diff, metric_steps, model_of, spawn_app, wait_for_job, wait_until,
    TestApp,
};
use serde_json::{json, Value};

async fn generated_dataset(app: &TestApp, count: usize) -> String {
    let v = app
        .post_accepted(
            "/v1/datasets/generate",
            &json!({"sea_states": [{"hs": 3.5, "tz": 8.5, "count": count}], "seed": 5,
                    "split": {"validation": 0.2, "test": 0.2}}),
        )
        .await;
    let job = wait_for_job(app, v["job"]["id"].as_str().unwrap(), 120).await;
    assert_eq!(job["state"], "succeeded", "{job}");
    v["dataset_id"].as_str().unwrap().to_string()
}

async fn submit(app: &TestApp, body: Value) -> reqwest::Response {
    app.post_json("/v1/jobs", &body).await
}

fn assert_same(a: &[f32], b: &[f32], what: &str) {
    assert_eq!(a.len(), b.len());
    let worst = max_abs_diff(a, b);
    assert!(
        worst == 0.0,
        "{what}: predictions differ by up to {worst:e}"
    );
}

#[tokio::test]
async fn generate_train_two_kinds_list_and_predict() {
    let app = spawn_app().await;
    let dataset_id = generated_dataset(&app, 20).await;
    let mut models = Vec::new();
    for kind in ["fno", "gru"] {
        let r = submit(
            &app,
            json!({"dataset_id": dataset_id, "response": "heave", "model": kind,
                                    "preset": "small", "epochs": 3, "seed": 1}),
        )
        .await;
        assert_eq!(r.status(), 202, "{kind}");
        let job: Value = r.json().await.unwrap();
        let done = wait_for_job(&app, job["id"].as_str().unwrap(), 300).await;
        assert_eq!(done["state"], "succeeded", "{done}");
        let trial = &done["result"]["trials"][0];
        let run_id = trial["run_id"].as_str().unwrap();
        // Every epoch's metrics are in the history, once each.
        let m: Value = app
            .get_json(&format!("/v1/runs/{run_id}/metrics?name=train_loss"))
            .await;
        assert_eq!(metric_steps(&m), vec![1, 2, 3], "{m}");
        let run: Value = app.get_json(&format!("/v1/runs/{run_id}")).await;
        assert_eq!(run["state"], "succeeded");
        assert!(run["test_metrics"]["test_mse"]
            .as_f64()
            .unwrap()
            .is_finite());
        assert!(run["code_version"]
            .as_str()
            .unwrap()
            .starts_with(env!("CARGO_PKG_VERSION")));
        models.push(trial["model_id"].as_str().unwrap().to_string());
    }
    // The runs list: newest first, filtered, paged, each with the model it registered.
    let runs: Value = app.get_json("/v1/runs?response=heave").await;
    let items = runs["items"].as_array().unwrap();
    assert_eq!(items.len(), 2, "{runs}");
    assert_eq!(items[0]["kind"], "gru", "newest first");
    assert_eq!(items[0]["model_ids"], json!([models[1]]));
    assert_eq!(items[1]["model_ids"], json!([models[0]]));
    let fno: Value = app.get_json("/v1/runs?kind=fno&state=succeeded").await;
    assert_eq!(fno["items"].as_array().unwrap().len(), 1);
    let page: Value = app.get_json("/v1/runs?limit=1").await;
    let cursor = page["next_cursor"].as_str().unwrap();
    let rest: Value = app
        .get_json(&format!("/v1/runs?limit=1&before={cursor}"))
        .await;
    assert_eq!(rest["items"][0]["kind"], "fno");
    let none: Value = app.get_json("/v1/runs?dataset_id=nope").await;
    assert!(none["items"].as_array().unwrap().is_empty());
    let bad = app.get("/v1/runs?limit=0").await;
    assert_eq!(bad.status(), 400);
    // A filter value none of the documented ones is refused by name (an empty page would hide it).
    for (query, named) in [
        ("state=succeded", "succeeded"),
        ("kind=fnord", "fnord"),
        ("response=yaw", "yaw"),
    ] {
        let bad = app.get(&format!("/v1/runs?{query}")).await;
        assert_eq!(bad.status(), 400, "{query}");
        let body = bad.text().await.unwrap();
        assert!(body.contains(named), "{query}: {body}");
    }

    let listed: Value = app.get_json("/v1/models?response=heave").await;
    let items = listed["items"].as_array().unwrap();
    assert_eq!(items.len(), 2);
    for item in items {
        assert!(item["metrics"]["test_rel_l2"].as_f64().unwrap().is_finite());
        assert_eq!(item["nt"], 1000);
    }

    // The server's prediction equals the library's on the downloaded checkpoint.
    let eta: Vec<f32> = (0..1000)
        .map(|i| 0.8 * ((i as f32) * 0.2 * 0.7).sin())
        .collect();
    for model_id in &models {
        let r = app
            .post_json(
                &format!("/v1/models/{model_id}/predict"),
                &json!({"eta": [eta.clone(), eta.clone()]}),
            )
            .await;
        assert_eq!(r.status(), 200);
        let v: Value = r.json().await.unwrap();
        assert_eq!(v["records"], 2);
        assert_eq!(v["unit"], "m");
        assert_eq!(v["t"].as_array().unwrap().len(), 1000);
        let served: Vec<f32> = v["prediction"][0]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect();

        let dir = app.checkpoint_dir(model_id).await;
        let model = seakeep::operators::load_checkpoint(dir.path()).unwrap();
        // Same batch and thread count as the server's call, so the same kernels in the same order.
        tch::set_num_threads(1);
        let batch: Vec<f32> = eta.iter().chain(eta.iter()).copied().collect();
        let local = seakeep::operators::predict(&model, &batch, 2, None).unwrap()[..1000].to_vec();
        assert_same(&served, &local, model_id);

        // The same through the Open Inference Protocol.
        let r = app.post_json(&format!("/v2/models/{model_id}/infer"), &json!({"id": "req-1", "inputs": [{"name": "eta", "shape": [1, 1000], "datatype": "FP32", "data": eta}]})).await;
        assert_eq!(r.status(), 200);
        let v: Value = r.json().await.unwrap();
        assert_eq!(v["id"], "req-1");
        assert_eq!(v["outputs"][0]["name"], "heave");
        assert_eq!(v["outputs"][0]["shape"], json!([1, 1000]));
        let oip: Vec<f32> = v["outputs"][0]["data"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32)
            .collect();
        let single = seakeep::operators::predict(&model, &eta, 1, None).unwrap();
        assert_same(&oip, &single, model_id);
        let meta: Value = app.get_json(&format!("/v2/models/{model_id}")).await;
        assert_eq!(meta["inputs"][0]["shape"], json!([-1, 1000]));
    }

    // Bad prediction inputs: 422 naming the problem.
    let m = &models[0];
    let cases = [
        (json!({"eta": vec![0.0; 999]}), "999"),
        (json!({"eta": [vec![0.0; 1000], vec![0.0; 10]]}), "record 1"),
        (json!({"eta": [1.0, null, 2.0]}), "eta"),
        (
            json!({"eta": vec![0.0; 1000], "ic": vec![0.0; 6]}),
            "omit ic",
        ),
        (json!({"wave": vec![0.0; 1000]}), "unknown field"),
    ];
    for (body, needle) in cases {
        let r = app
            .post_json(&format!("/v1/models/{m}/predict"), &body)
            .await;
        let msg = expect_error(r, 422, "invalid_input").await;
        assert!(msg.contains(needle), "{needle}: {msg}");
    }
    let r = app
        .post_json("/v1/models/nope/predict", &json!({"eta": [0.0]}))
        .await;
    expect_error(r, 404, "not_found").await;
    let r = app.post_json(&format!("/v2/models/{m}/infer"), &json!({"inputs": [{"name": "eta", "shape": [1, 10], "datatype": "FP32", "data": vec![0.0; 10]}]})).await;
    assert_eq!(r.status(), 400);
    let v: Value = r.json().await.unwrap();
    assert!(
        v["error"].as_str().unwrap().contains("[batch, 1000]"),
        "{v}"
    );

    // Deleting a model removes it and its checkpoint.
    let r = app.delete(&format!("/v1/models/{m}")).await;
    assert_eq!(r.status(), 200);
    assert!(!app.dir.path().join("models").join(m).exists());
    let r = app.get(&format!("/v1/models/{m}")).await;
    expect_error(r, 404, "not_found").await;
}

#[tokio::test]
async fn cancelling_a_training_job_stops_it() {
    let app = spawn_app().await;
    let dataset_id = generated_dataset(&app, 12).await;
    let r = submit(
        &app,
        json!({"dataset_id": dataset_id, "response": "pitch", "model": "fno",
                                "preset": "small", "epochs": 10000}),
    )
    .await;
    let job: Value = r.json().await.unwrap();
    let id = id_of(&job);
    wait_until(&app, &id, 120, |j| {
        j["progress"].as_f64().unwrap_or(0.0) > 0.0
    })
    .await;
    let done = app.cancel_job(&id).await;
    assert_eq!(done["runs"][0]["state"], "cancelled");
    let models: Value = app.get_json("/v1/models").await;
    assert!(models["items"].as_array().unwrap().is_empty());
    // The event stream replays the job's history and ends at its terminal state.
    let text = app.get_text(&format!("/v1/jobs/{id}/events")).await;
    assert!(text.contains("event: progress"), "{text}");
    assert!(
        text.trim_end().ends_with(r#"data: {"state":"cancelled"}"#),
        "{text}"
    );
}

#[tokio::test]
async fn bad_training_jobs_are_refused_and_enqueue_nothing() {
    let app = spawn_app().await;
    let dataset_id = generated_dataset(&app, 3).await;
    let cases = [
        (
            json!({"dataset_id": "nope", "response": "heave", "model": "fno"}),
            422,
            "names no dataset",
        ),
        (
            json!({"dataset_id": dataset_id, "response": "heave", "model": "transformer"}),
            422,
            "unknown model kind",
        ),
        (
            json!({"dataset_id": dataset_id, "response": "yaw", "model": "fno"}),
            422,
            "yaw",
        ),
        (
            json!({"dataset_id": dataset_id, "response": "heave", "model": "fno", "trials": 0}),
            422,
            "trials",
        ),
        (
            json!({"dataset_id": dataset_id, "response": "heave", "model": "fno", "preset": "huge"}),
            422,
            "unknown preset",
        ),
        (
            json!({"dataset_id": dataset_id, "response": "heave", "model": "fno", "epochs": 0}),
            422,
            "at least 1",
        ),
        (
            json!({"dataset_id": dataset_id, "response": "heave", "model": "fno", "learning_rate": -1.0}),
            422,
            "learning_rate",
        ),
        (
            json!({"dataset_id": dataset_id, "response": "heave", "model": "fno", "epoch": 3}),
            422,
            "unknown field",
        ),
        (
            json!({"dataset_id": dataset_id, "response": "heave"}),
            422,
            "model kind",
        ),
        (
            json!({"dataset_id": dataset_id, "response": "heave", "spec": {"kind": "fno", "nt": 500, "width": 8, "layers": 1, "modes": 4}}),
            422,
            "500",
        ),
        (
            json!({"dataset_id": dataset_id, "response": "heave", "spec": {"kind": "fno", "nt": 1000, "outputs": 2, "width": 8, "layers": 1, "modes": 4}}),
            422,
            "spec.outputs is 2",
        ),
        (
            json!({"dataset_id": dataset_id, "response": "heave", "model": "gru", "precision": "bf16"}),
            422,
            "gru trains in f32 only; bf16 training is for fno",
        ),
        (
            json!({"dataset_id": dataset_id, "response": "heave", "model": "fno", "precision": "f16"}),
            422,
            "precision",
        ),
    ];
    for (body, status, needle) in cases {
        let r = submit(&app, body.clone()).await;
        let msg = expect_error(r, status, "invalid_input").await;
        assert!(msg.contains(needle), "{body}: {msg}");
    }
    let jobs: Value = app.get_json("/v1/jobs?state=queued").await;
    assert!(jobs["items"].as_array().unwrap().is_empty());
    let r = app.get("/v1/jobs?state=sleeping").await;
    expect_error(r, 400, "bad_request").await;
    let r = app.get("/v1/jobs/nope").await;
    expect_error(r, 404, "not_found").await;
}

#[tokio::test]
async fn predictions_beyond_the_concurrency_bound_get_429_with_retry_after() {
    let app = common::spawn_app_with(|c| {
        c.max_concurrent_predictions = Some(1);
        c.predict_queue_wait_ms = 0;
    })
    .await;
    let dataset_id = generated_dataset(&app, 6).await;
    let job: Value = submit(
        &app,
        json!({"dataset_id": dataset_id, "response": "heave", "model": "fno",
                                         "preset": "small", "epochs": 1}),
    )
    .await
    .json()
    .await
    .unwrap();
    let done = wait_for_job(&app, job["id"].as_str().unwrap(), 120).await;
    let model = model_of(&done);
    let body = json!({"eta": vec![vec![0.5f32; 1000]; 300]});
    let requests = (0..6).map(|_| {
        let req = app
            .client
            .post(app.url(&format!("/v1/models/{model}/predict")))
            .json(&body);
        async move { req.send().await.unwrap() }
    });
    let responses = futures_util::future::join_all(requests).await;
    let mut ok = 0;
    let mut busy = 0;
    for r in responses {
        match r.status().as_u16() {
            200 => ok += 1,
            429 => {
                assert_eq!(r.headers()["retry-after"], "1");
                expect_error(r, 429, "overloaded").await;
                busy += 1;
            }
            other => panic!("unexpected status {other}"),
        }
    }
    assert!(ok >= 1 && busy >= 1, "{ok} served, {busy} refused");
}

#[tokio::test]
async fn a_linear_job_fits_reports_skill_and_refuses_records_too_short_for_its_taps() {
    let app = spawn_app().await;
    // 30 records of 40 points: shorter than the paper preset's 50 non-causal taps.
    let id = app.upload(common::sample_npz(30, 40, 3), "short").await;
    let ds: Value = app.get_json(&format!("/v1/datasets/{id}")).await;
    let p = &ds["summary"]["predictability"]["heave"];
    assert_eq!(p["records_used"], 30, "{ds}");
    assert_eq!(p["heldout"], "validation+test");
    assert!(p["trivial_mse"].as_f64().unwrap() > 0.0);
    let r = submit(
        &app,
        json!({"dataset_id": id, "response": "heave", "model": "linear"}),
    )
    .await;
    let msg = expect_error(r, 422, "invalid_input").await;
    assert!(
        msg.contains("too short") && msg.contains("50 non-causal taps"),
        "{msg}"
    );
    // The small preset's taps fit: the job trains and reports skill and the fluctuation L2.
    let r = submit(
        &app,
        json!({"dataset_id": id, "response": "heave", "model": "linear", "preset": "small"}),
    )
    .await;
    assert_eq!(r.status(), 202);
    let job: Value = r.json().await.unwrap();
    let done = wait_for_job(&app, job["id"].as_str().unwrap(), 120).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let test = &done["result"]["trials"][0]["test"];
    let (mse, trivial) = (
        test["test_mse"].as_f64().unwrap(),
        test["trivial_test_mse"].as_f64().unwrap(),
    );
    let skill = test["test_skill"].as_f64().unwrap();
    assert!((skill - (1.0 - mse / trivial)).abs() < 1e-12, "{test}");
    assert!(test["test_fluct_rel_l2"].as_f64().unwrap() > 0.0);
    let model_id = done["result"]["trials"][0]["model_id"].as_str().unwrap();
    let m: Value = app.get_json(&format!("/v1/models/{model_id}")).await;
    assert_eq!(m["kind"], "linear");
}

#[tokio::test]
async fn an_fno_trains_in_bf16_when_asked_and_its_run_says_so() {
    let app = spawn_app().await;
    let dataset_id = generated_dataset(&app, 12).await;
    let r = submit(
        &app,
        json!({"dataset_id": dataset_id, "response": "heave", "model": "fno",
               "preset": "small", "epochs": 2, "precision": "bf16"}),
    )
    .await;
    assert_eq!(r.status(), 202);
    let job: Value = r.json().await.unwrap();
    let done = wait_for_job(&app, job["id"].as_str().unwrap(), 300).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let run_id = done["result"]["trials"][0]["run_id"].as_str().unwrap();
    let run: Value = app.get_json(&format!("/v1/runs/{run_id}")).await;
    assert_eq!(run["params"]["options"]["precision"], "bf16", "{run}");
    assert!(run["test_metrics"]["test_mse"]
        .as_f64()
        .unwrap()
        .is_finite());
    // An f32 training's options leave the field out (runs recorded before it read the same).
    let r = submit(
        &app,
        json!({"dataset_id": dataset_id, "response": "heave", "model": "fno",
               "preset": "small", "epochs": 1}),
    )
    .await;
    let job: Value = r.json().await.unwrap();
    let done = wait_for_job(&app, job["id"].as_str().unwrap(), 300).await;
    let run_id = done["result"]["trials"][0]["run_id"].as_str().unwrap();
    let run: Value = app.get_json(&format!("/v1/runs/{run_id}")).await;
    assert!(run["params"]["options"].get("precision").is_none(), "{run}");
}
