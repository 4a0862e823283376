//! Studies over HTTP: a two-kind study finishes with a table whose numbers are its runs' own; cancelling
//! a study stops its jobs; a study naming an unknown kind or dataset is refused and enqueues nothing.
mod common;

use common::{expect_error, spawn_app, TestApp};
use serde_json::{json, Value};

async fn dataset(app: &TestApp) -> String {
    let v: Value = app
        .post_json(
            "/v1/datasets/generate",
            &json!({"sea_states": [{"hs": 3.5, "tz": 8.5, "count": 15}], "seed": 9}),
        )
        .await
        .json()
        .await
        .unwrap();
    let job = common::wait_for_job(app, v["job"]["id"].as_str().unwrap(), 120).await;
    assert_eq!(job["state"], "succeeded");
    v["dataset_id"].as_str().unwrap().to_string()
}

async fn wait_finished(app: &TestApp, id: &str, timeout_s: u64) -> Value {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(timeout_s);
    loop {
        let s: Value = app.get_json(&format!("/v1/studies/{id}")).await;
        if s["finished"] == true {
            return s;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "study not finished: {s}"
        );
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
    }
}

#[tokio::test]
async fn a_two_kind_study_compares_its_runs() {
    let app = spawn_app().await;
    let d = dataset(&app).await;
    let r = app.post_json("/v1/studies", &json!({"dataset_id": d, "responses": "heave", "kinds": ["fno", "gru"], "preset": "small",
                      "epochs": 2, "trials": 2, "seed": 3, "name": "fno-vs-gru"})).await;
    assert_eq!(r.status(), 202);
    let created: Value = r.json().await.unwrap();
    assert_eq!(created["jobs"], 4);
    let id = created["id"].as_str().unwrap().to_string();
    let study = wait_finished(&app, &id, 300).await;
    assert_eq!(study["jobs_by_state"]["succeeded"], 4, "{study}");
    let rows = study["comparison"]["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 2);
    let mut means = Vec::new();
    for row in rows {
        let kind = row["kind"].as_str().unwrap();
        // The row's numbers are the mean and sample std of its runs' own test metrics.
        let mut mses = Vec::new();
        for t in study["trials"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|t| t["kind"] == kind)
        {
            let run: Value = app
                .get(&format!("/v1/runs/{}", t["run_id"].as_str().unwrap()))
                .await
                .json()
                .await
                .unwrap();
            mses.push(run["test_metrics"]["test_mse"].as_f64().unwrap());
        }
        assert_eq!(mses.len(), 2);
        let mean = (mses[0] + mses[1]) / 2.0;
        let std = ((mses[0] - mean).powi(2) + (mses[1] - mean).powi(2)).sqrt();
        assert!(
            (row["test_mse"]["mean"].as_f64().unwrap() - mean).abs() <= 1e-12 * mean.abs().max(1.0),
            "{row}"
        );
        assert!(
            (row["test_mse"]["std"].as_f64().unwrap() - std).abs() <= 1e-12 * std.abs().max(1.0),
            "{row}"
        );
        assert_eq!(row["model_ids"].as_array().unwrap().len(), 2);
        assert!(row["inference_ms_per_record"]["mean"].as_f64().unwrap() > 0.0);
        means.push((mean, kind.to_string()));
    }
    means.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert_eq!(
        study["comparison"]["best"]["heave"]["kind"],
        means[0].1.as_str()
    );
    let list: Value = app.get_json("/v1/studies").await;
    assert_eq!(list["items"][0]["id"], id.as_str());
    // The event stream ends with the finished table.
    let text = app.get_text(&format!("/v1/studies/{id}/events")).await;
    assert!(text.contains("event: finished"), "{text}");
}

#[tokio::test]
async fn cancelling_a_study_stops_all_its_jobs() {
    let app = spawn_app().await;
    let d = dataset(&app).await;
    let created: Value = app.post_json("/v1/studies", &json!({"dataset_id": d, "responses": ["heave", "pitch"], "kinds": ["fno"], "preset": "small", "epochs": 100000})).await
        .json()
        .await
        .unwrap();
    let id = created["id"].as_str().unwrap().to_string();
    let r = app
        .client
        .post(app.url(&format!("/v1/studies/{id}/cancel")))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let study = wait_finished(&app, &id, 120).await;
    assert_eq!(study["jobs_by_state"]["cancelled"], 2, "{study}");
}

#[tokio::test]
async fn bad_studies_are_refused_and_enqueue_nothing() {
    let app = spawn_app().await;
    let d = dataset(&app).await;
    let cases = [
        (
            json!({"dataset_id": d, "responses": "heave", "kinds": ["fno", "lstm"]}),
            "lstm",
        ),
        (
            json!({"dataset_id": "missing", "responses": "heave", "kinds": "all"}),
            "names no dataset",
        ),
        (
            json!({"dataset_id": d, "responses": "heave", "kinds": "everything"}),
            "everything",
        ),
        (
            json!({"dataset_id": d, "responses": [], "kinds": "all"}),
            "at least one response",
        ),
        (
            json!({"dataset_id": d, "responses": "heave", "kinds": ["fno"], "presets": {"gru": "small"}}),
            "gru",
        ),
        (
            json!({"dataset_id": d, "responses": "heave", "kinds": "all", "trials": 50}),
            "trials",
        ),
        (
            json!({"dataset_id": d, "responses": "heave", "kinds": ["fno"], "preset": "giant"}),
            "preset",
        ),
    ];
    for (body, needle) in cases {
        let r = app.post_json("/v1/studies", &body).await;
        let msg = expect_error(r, 422, "invalid_input").await;
        assert!(msg.contains(needle), "{body}: {msg}");
    }
    let jobs: Value = app.get_json("/v1/jobs?state=queued").await;
    assert!(jobs["items"].as_array().unwrap().is_empty());
    let studies: Value = app.get_json("/v1/studies").await;
    assert!(studies["items"].as_array().unwrap().is_empty());
    let r = app.get("/v1/studies/nope").await;
    expect_error(r, 404, "not_found").await;
}
