//! Dataset generation over HTTP: a job that runs the simulator, determinism by seed, idempotent
//! submission, cancellation, and JSON bodies that are malformed, invalid, mistyped or too large.
mod common;

use common::{expect_error, id_of, spawn_app, spawn_app_with, wait_for_job, wait_until, TestApp};
use seakeep::dataset::{self, Response};
use serde_json::{json, Value};

async fn generate(app: &TestApp, body: Value) -> Value {
    app.post_accepted("/v1/datasets/generate", &body).await
}

async fn counts(app: &TestApp) -> (usize, usize) {
    let jobs: Value = app.get_json("/v1/jobs").await;
    let ds: Value = app.get_json("/v1/datasets").await;
    (
        jobs["items"].as_array().unwrap().len(),
        ds["items"].as_array().unwrap().len(),
    )
}

#[tokio::test]
async fn generated_dataset_is_ready_complete_and_deterministic() {
    let app = spawn_app().await;
    let body =
        json!({"name": "hs5.5", "sea_states": [{"hs": 5.5, "tz": 13.5, "count": 3}], "seed": 11});
    let mut shas = Vec::new();
    for _ in 0..2 {
        let submitted = generate(&app, body.clone()).await;
        assert_eq!(submitted["records"], 3);
        let job = wait_for_job(&app, submitted["job"]["id"].as_str().unwrap(), 120).await;
        assert_eq!(job["state"], "succeeded", "{job}");
        assert_eq!(job["result"]["records"], 3);
        let id = submitted["dataset_id"].as_str().unwrap();
        let d: Value = app.get_json(&format!("/v1/datasets/{id}")).await;
        assert_eq!(d["status"], "ready");
        assert_eq!(d["source"], "generated");
        assert_eq!(d["name"], "hs5.5");
        assert_eq!(d["summary"]["nt"], 1000);
        let bytes = app.download_dataset(id).await;
        let ds = dataset::read_bytes(&bytes, dataset::Format::Npz).unwrap();
        assert_eq!(ds.len(), 3);
        for r in Response::ALL {
            assert!(ds.responses[&r].iter().all(|v| v.is_finite()), "{r:?}");
        }
        shas.push(d["sha256"].as_str().unwrap().to_string());
    }
    assert_eq!(shas[0], shas[1], "same request, same seed, same bytes");
}

#[tokio::test]
async fn idempotency_key_returns_the_first_submission() {
    let app = spawn_app().await;
    let body = json!({"sea_states": [{"hs": 2.5, "tz": 9.5, "count": 1}], "seed": 1});
    let send = |key: &'static str, body: Value| {
        let req = app
            .client
            .post(app.url("/v1/datasets/generate"))
            .header("idempotency-key", key)
            .json(&body);
        async move { req.send().await.unwrap() }
    };
    let first = send("k-1", body.clone()).await;
    assert_eq!(first.status(), 202);
    let first: Value = first.json().await.unwrap();
    let again = send("k-1", body.clone()).await;
    assert_eq!(again.status(), 200);
    let again: Value = again.json().await.unwrap();
    assert_eq!(first["job"]["id"], again["job"]["id"]);
    let other = send(
        "k-1",
        json!({"sea_states": [{"hs": 2.5, "tz": 9.5, "count": 2}]}),
    )
    .await;
    expect_error(other, 409, "conflict").await;
    assert_eq!(counts(&app).await, (1, 1));
}

#[tokio::test]
async fn cancelling_a_generation_stops_it_and_leaves_no_file() {
    let app = spawn_app().await;
    let submitted = generate(
        &app,
        json!({"sea_states": [{"hs": 5.5, "tz": 13.5, "count": 20000}]}),
    )
    .await;
    let id = id_of(&submitted["job"]);
    wait_until(&app, &id, 60, |j| j["state"] == "running").await;
    app.cancel_job(&id).await;
    let d: Value = app
        .get(&format!(
            "/v1/datasets/{}",
            submitted["dataset_id"].as_str().unwrap()
        ))
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(d["status"], "failed");
    let files: Vec<_> = std::fs::read_dir(app.dir.path().join("datasets"))
        .unwrap()
        .collect();
    assert!(files.is_empty(), "{files:?}");
    let r = app.post_empty(&format!("/v1/jobs/{id}/cancel")).await;
    expect_error(r, 409, "conflict").await;
}

#[tokio::test]
async fn bad_generation_requests_get_4xx_and_enqueue_nothing() {
    let app = spawn_app_with(|c| c.max_json_bytes = 4096).await;
    let url = app.url("/v1/datasets/generate");
    let cases: Vec<(&str, reqwest::RequestBuilder, u16, &str)> = vec![
        (
            "malformed json",
            app.client.post(&url).header("content-type", "application/json").body("{\"sea_states\": ["),
            400,
            "bad_request",
        ),
        ("not json", app.client.post(&url).header("content-type", "text/plain").body("hs=5"), 415, "unsupported_media_type"),
        ("unknown field", app.client.post(&url).json(&json!({"sea_states": [], "hss": 1})), 422, "invalid_input"),
        ("negative hs", app.client.post(&url).json(&json!({"sea_states": [{"hs": -1.0, "tz": 8.0, "count": 2}]})), 422, "invalid_input"),
        ("neither states nor case", app.client.post(&url).json(&json!({"seed": 3})), 422, "invalid_input"),
        ("case 11", app.client.post(&url).json(&json!({"case": {"case": 11, "response": "heave"}})), 422, "invalid_input"),
        ("wrong type", app.client.post(&url).json(&json!({"sea_states": "many"})), 422, "invalid_input"),
        ("name not a string", app.client.post(&url).json(&json!({"name": 5, "sea_states": [{"hs": 1.5, "tz": 6.5, "count": 1}]})), 422, "invalid_input"),
        (
            "too large",
            app.client.post(&url).json(&json!({"sea_states": [{"hs": 1.5, "tz": 6.5, "count": 1}], "pad": "x".repeat(10_000)})),
            413,
            "payload_too_large",
        ),
        ("array body", app.client.post(&url).json(&json!([1, 2])), 422, "invalid_input"),
    ];
    for (what, req, status, code) in cases {
        let msg = expect_error(req.send().await.unwrap(), status, code).await;
        assert!(!msg.is_empty(), "{what}");
    }
    assert_eq!(counts(&app).await, (0, 0));
}

#[tokio::test]
async fn token_is_required_on_mutating_routes_when_set() {
    let app = spawn_app_with(|c| c.api_token = Some("s3cret".into())).await;
    let body = json!({"sea_states": [{"hs": 1.5, "tz": 6.5, "count": 1}]});
    let r = app.post_json("/v1/datasets/generate", &body).await;
    expect_error(r, 401, "unauthorized").await;
    let with_token = |token: &str| {
        app.client
            .post(app.url("/v1/datasets/generate"))
            .bearer_auth(token)
            .json(&body)
            .send()
    };
    expect_error(with_token("wrong").await.unwrap(), 401, "unauthorized").await;
    assert_eq!(with_token("s3cret").await.unwrap().status(), 202);
    for open in ["/healthz", "/readyz", "/metrics", "/v1/version", "/v1/jobs"] {
        assert_eq!(app.get(open).await.status(), 200, "{open}");
    }
}

/// The simulator's options over HTTP: the dataset records which simulator and options made it (in its
/// summary and in its NPZ), and unknown or out-of-range options are refused with the field named.
#[tokio::test]
async fn simulator_options_are_recorded_and_bad_ones_named() {
    let app = spawn_app().await;
    let body = json!({"sea_states": [{"hs": 3.5, "tz": 8.5, "count": 2}], "seed": 4,
                      "options": {"mooring": "quasi-static", "build_up_s": 15}});
    let submitted = generate(&app, body).await;
    let job = wait_for_job(&app, submitted["job"]["id"].as_str().unwrap(), 120).await;
    assert_eq!(job["state"], "succeeded", "{job}");
    let id = submitted["dataset_id"].as_str().unwrap();
    let d: Value = app.get_json(&format!("/v1/datasets/{id}")).await;
    let sim = &d["summary"]["simulator"];
    assert_eq!(sim["revision"], seakeep::sea::SIMULATOR_REVISION, "{d}");
    assert_eq!(sim["options"]["mooring"], "quasi-static");
    assert_eq!(sim["options"]["build_up_s"], 15.0);
    assert_eq!(
        sim["options"]["line"]["segments"], 32,
        "defaults are spelled out"
    );
    let bytes = app.download_dataset(id).await;
    let text = dataset::npz_attribute(&bytes, dataset::SIMULATOR_ARRAY).expect("simulator array");
    let in_file: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(&in_file, sim);

    let states = json!([{"hs": 3.5, "tz": 8.5, "count": 2}]);
    let cases = [
        (json!({"mooring": "elastic"}), "mooring"),
        (json!({"build_up": 20}), "build_up"),
        (json!({"build_up_s": -1}), "options.build_up_s"),
        (json!({"warm_up_s": 5000}), "options.warm_up_s"),
        (
            json!({"hull_drag": {"column_cd": 50}}),
            "options.hull_drag.column_cd",
        ),
        (json!({"line": {"segments": 1}}), "options.line.segments"),
        (json!({"line": {"dt_s": 0.05}}), "options.line.dt_s"),
        (json!({"line": {"dt_s": 0.003}}), "options.line.dt_s"),
        (json!({"pretension_kn": 20000}), "options.pretension_kn"),
        (
            json!({"line": {"refined_top_m": 5000}}),
            "options.line.refined_top_m",
        ),
    ];
    for (options, field) in cases {
        let r = app
            .post_json(
                "/v1/datasets/generate",
                &json!({"sea_states": states, "options": options}),
            )
            .await;
        let msg = expect_error(r, 422, "invalid_input").await;
        assert!(msg.contains(field), "{options}: {msg}");
    }
    // only the successful generation was enqueued
    assert_eq!(counts(&app).await, (1, 1));
}
