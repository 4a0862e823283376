//! The server's limits are configuration and hold: a full queue refuses jobs, generations and whole
//! studies (429 with Retry-After, nothing half-enqueued); a job past its time-out fails with the reason
//! and leaves no partial files; finished jobs past the retention are swept with their files; request
//! bodies, uploads and generation sizes are bounded.
mod common;

use std::time::Duration;

use common::{expect_error, id_of, model_of, sample_npz, spawn_app_with, wait_for_job, TestApp};
use seakeep::config::ServeConfig;
use seakeep::server::Application;
use serde_json::{json, Value};

fn train_body(dataset: &str, epochs: usize) -> Value {
    json!({"dataset_id": dataset, "response": "heave", "model": "fno", "preset": "small", "epochs": epochs})
}

/// A server configured by `edit`, holding an uploaded dataset (20 records of 64 points, `seed`) named
/// `name`; returns the server and the dataset's id.
async fn app_with_dataset(
    edit: impl FnOnce(&mut ServeConfig),
    seed: u64,
    name: &str,
) -> (TestApp, String) {
    let app = spawn_app_with(edit).await;
    let ds = app.upload(sample_npz(20, 64, seed), name).await;
    (app, ds)
}

/// `POST /v1/jobs` of `body` with an `Idempotency-Key`.
async fn post_keyed(app: &TestApp, key: &str, body: &Value) -> reqwest::Response {
    app.client
        .post(app.url("/v1/jobs"))
        .header("idempotency-key", key)
        .json(body)
        .send()
        .await
        .unwrap()
}

async fn queued(app: &TestApp) -> usize {
    app.get_json("/v1/jobs?state=queued&limit=100").await["items"]
        .as_array()
        .unwrap()
        .len()
}

#[tokio::test]
async fn a_full_queue_refuses_jobs_generations_and_whole_studies() {
    // No workers: whatever is submitted stays queued.
    let (app, ds) = app_with_dataset(
        |c| {
            c.workers = 0;
            c.max_queued_jobs = 3;
        },
        1,
        "limits",
    )
    .await;
    let mut ids = Vec::new();
    for e in 1..=3 {
        ids.push(id_of(
            &app.post_accepted("/v1/jobs", &train_body(&ds, e)).await,
        ));
    }
    let r = app.post_json("/v1/jobs", &train_body(&ds, 9)).await;
    let retry = r.headers().get("retry-after").cloned();
    let msg = expect_error(r, 429, "overloaded").await;
    assert!(
        msg.contains("queue is full") && msg.contains("--max-queued-jobs"),
        "{msg}"
    );
    assert!(retry
        .and_then(|v| v.to_str().ok()?.parse::<u64>().ok())
        .is_some_and(|s| s > 0));

    let gen = json!({"sea_states": [{"hs": 2.5, "tz": 7.5, "count": 1}], "seed": 1});
    let r = app.post_json("/v1/datasets/generate", &gen).await;
    expect_error(r, 429, "overloaded").await;
    // The refused generation left no dataset behind.
    let datasets = app.get_json("/v1/datasets").await;
    assert_eq!(datasets["items"].as_array().unwrap().len(), 1, "{datasets}");

    // A repeated submission of a queued job (same Idempotency-Key) is not new work: still answered.
    let keyed = post_keyed(&app, "k-1", &train_body(&ds, 11)).await;
    expect_error(keyed, 429, "overloaded").await;

    // Room for one job: a study of two is refused whole, then a single job fits.
    let r = app
        .post_json(&format!("/v1/jobs/{}/cancel", ids[0]), &json!({}))
        .await;
    assert_eq!(r.status(), 200);
    let study = json!({"dataset_id": ds, "responses": ["heave"], "kinds": ["fno", "gru"], "trials": 1,
                       "epochs": 1, "preset": "small"});
    let r = app.post_json("/v1/studies", &study).await;
    let msg = expect_error(r, 429, "overloaded").await;
    assert!(msg.contains("queue is full"), "{msg}");
    assert_eq!(
        queued(&app).await,
        2,
        "no job of the refused study was enqueued"
    );
    let studies = app.get_json("/v1/studies").await;
    assert!(studies["items"].as_array().unwrap().is_empty(), "{studies}");
    let keyed = post_keyed(&app, "k-1", &train_body(&ds, 11)).await;
    assert_eq!(keyed.status(), 202);
    assert_eq!(queued(&app).await, 3);
    // Full again; the repeat of the job just accepted is answered with that job, not refused.
    let again = post_keyed(&app, "k-1", &train_body(&ds, 11)).await;
    assert_eq!(again.status(), 200);
}

#[tokio::test]
async fn a_job_past_its_time_out_fails_with_the_reason_and_leaves_no_partial_files() {
    let (app, ds) = app_with_dataset(
        |c| {
            c.jobs.job_timeout_s = 1;
            c.jobs.checkpoint_interval_s = 0;
        },
        2,
        "timeout",
    )
    .await;
    // Far more epochs than a second holds.
    let id = id_of(
        &app.post_accepted("/v1/jobs", &train_body(&ds, 1_000_000))
            .await,
    );
    let job = wait_for_job(&app, &id, 120).await;
    assert_eq!(job["state"], "failed", "{job}");
    let error = job["error"].as_str().unwrap();
    assert!(
        error.contains("--job-timeout-s") && error.contains("1 s"),
        "{error}"
    );
    let run = &job["runs"][0];
    assert_eq!(run["state"], "failed", "{run}");
    let run_id = run["id"].as_str().unwrap();
    assert!(
        !app.dir.path().join("runs").join(run_id).exists(),
        "resume state of a timed-out run removed"
    );
    let models = app.get_json("/v1/models").await;
    assert!(models["items"].as_array().unwrap().is_empty(), "{models}");
    let files = app.files();
    assert_eq!(files, vec![format!("datasets/{ds}.npz")], "{files:?}");
}

#[tokio::test]
async fn generation_size_and_bodies_are_bounded() {
    let app = spawn_app_with(|c| {
        c.max_generate_records = 10;
        c.max_json_bytes = 4096;
        c.max_upload_bytes = 2048;
    })
    .await;
    let r = app
        .post_json(
            "/v1/datasets/generate",
            &json!({"sea_states": [{"hs": 2.5, "tz": 7.5, "count": 11}], "seed": 1}),
        )
        .await;
    let msg = expect_error(r, 422, "invalid_input").await;
    assert!(
        msg.contains("--max-generate-records") && msg.contains("11"),
        "{msg}"
    );
    // Far beyond any limit: refused from the counts, not after planning 10^15 records (the fuzz's
    // server was killed for memory by one such request).
    let r = app
        .post_json(
            "/v1/datasets/generate",
            &json!({"sea_states": [{"hs": 2.5, "tz": 7.5, "count": 4_334_453_836_699_984u64},
                                   {"hs": 2.5, "tz": 7.5, "count": 7_652_429_828u64}], "seed": 1}),
        )
        .await;
    let msg = expect_error(r, 422, "invalid_input").await;
    assert!(msg.contains("at most 100000"), "{msg}");
    let r = app
        .post_json(
            "/v1/jobs",
            &json!({"dataset_id": "x".repeat(5000), "response": "heave"}),
        )
        .await;
    expect_error(r, 413, "payload_too_large").await;
    let r = app
        .client
        .post(app.url("/v1/datasets?name=big"))
        .body(sample_npz(4, 64, 3))
        .send()
        .await
        .unwrap();
    let msg = expect_error(r, 413, "payload_too_large").await;
    assert!(msg.contains("--max-upload-bytes"), "{msg}");
    let jobs = app.get_json("/v1/jobs").await;
    assert!(jobs["items"].as_array().unwrap().is_empty(), "{jobs}");
    assert!(app.files().is_empty(), "{:?}", app.files());
}

async fn serve(
    dir: &std::path::Path,
    edit: impl FnOnce(&mut ServeConfig),
) -> (
    TestApp,
    tokio::task::JoinHandle<()>,
    tokio::sync::oneshot::Sender<()>,
) {
    let mut config = ServeConfig::for_data_dir(dir);
    edit(&mut config);
    let listener = tokio::net::TcpListener::bind(config.bind).await.unwrap();
    let app = Application::build(config, listener).await.unwrap();
    let addr = app.local_addr().unwrap();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let handle = tokio::spawn(async move {
        app.run_until(async {
            let _ = rx.await;
        })
        .await
        .unwrap();
    });
    let holder = tempfile::tempdir().unwrap();
    (
        TestApp {
            addr,
            client: reqwest::Client::new(),
            dir: holder,
        },
        handle,
        tx,
    )
}

#[tokio::test]
async fn finished_jobs_past_the_retention_are_swept_with_their_files_and_models_are_kept() {
    let dir = tempfile::tempdir().unwrap();
    let (app, handle, stop) = serve(dir.path(), |c| c.retention_days = 0.0).await;
    let ds = app.upload(sample_npz(20, 64, 4), "retention").await;
    // One job trains and registers a model; a generation is cancelled while queued behind it.
    let ok = id_of(&app.post_accepted("/v1/jobs", &train_body(&ds, 2)).await);
    let gen = app
        .post_accepted(
            "/v1/datasets/generate",
            &json!({"sea_states": [{"hs": 2.5, "tz": 7.5, "count": 200}], "seed": 1}),
        )
        .await;
    let gen_id = id_of(&gen["job"]);
    let gen_ds = gen["dataset_id"].as_str().unwrap().to_string();
    let r = app
        .post_json(&format!("/v1/jobs/{gen_id}/cancel"), &json!({}))
        .await;
    assert_eq!(r.status(), 200);
    let done = wait_for_job(&app, &ok, 120).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let gen_job = wait_for_job(&app, &gen_id, 120).await;
    assert_eq!(gen_job["state"], "cancelled");
    // A cancelled generation's dataset is failed, not 'generating' forever.
    let d = app.get_json(&format!("/v1/datasets/{gen_ds}")).await;
    assert_eq!(d["status"], "failed", "{d}");
    let model = model_of(&done);
    stop.send(()).unwrap();
    handle.await.unwrap();

    // Restart with a retention of about a millisecond: the start-up sweep deletes what finished.
    tokio::time::sleep(Duration::from_millis(20)).await;
    let (app, handle, stop) = serve(dir.path(), |c| c.retention_days = 1e-8).await;
    let gone = app.get(&format!("/v1/jobs/{gen_id}")).await;
    expect_error(gone, 404, "not_found").await;
    let gone = app.get(&format!("/v1/datasets/{gen_ds}")).await;
    expect_error(gone, 404, "not_found").await;
    let cancelled = app.get_json("/v1/jobs?state=cancelled").await;
    assert!(
        cancelled["items"].as_array().unwrap().is_empty(),
        "{cancelled}"
    );
    // The job that registered a model is kept with its run and metrics, and the model still predicts.
    let kept = app.get_json(&format!("/v1/jobs/{ok}")).await;
    assert_eq!(kept["state"], "succeeded", "{kept}");
    let run = kept["runs"][0]["id"].as_str().unwrap();
    let m = app
        .get_json(&format!("/v1/runs/{run}/metrics?name=train_loss"))
        .await;
    assert_eq!(m["metrics"].as_array().unwrap().len(), 2, "{m}");
    let p = app
        .post_json(
            &format!("/v1/models/{model}/predict"),
            &json!({"eta": vec![0.1f32; 64]}),
        )
        .await;
    assert_eq!(p.status(), 200);
    // The uploaded dataset stays: retention applies to jobs, not to the user's data.
    let d = app.get_json(&format!("/v1/datasets/{ds}")).await;
    assert_eq!(d["status"], "ready");
    let files = common::files_under(dir.path());
    assert!(
        files
            .iter()
            .all(|f| f.starts_with("datasets/") || f.starts_with("models/")),
        "{files:?}"
    );
    stop.send(()).unwrap();
    handle.await.unwrap();
}

#[tokio::test]
async fn files_no_row_owns_are_removed_at_start_up() {
    let dir = tempfile::tempdir().unwrap();
    for (sub, name) in [
        ("tmp", "upload-dead.part"),
        ("datasets", ".0191-dead.npz.tmp-1-0"),
        ("datasets", "0191-dead.npz"),
        ("models", ".tmp-0191-dead/weights.safetensors"),
        ("models", "0191-dead/weights.safetensors"),
        ("runs", "0191-dead/state.json"),
    ] {
        let p = dir.path().join(sub).join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, b"left by a killed server").unwrap();
    }
    let (_app, handle, stop) = serve(dir.path(), |_| {}).await;
    let left = common::files_under(dir.path());
    assert!(left.is_empty(), "{left:?}");
    for sub in ["models", "runs"] {
        let entries: Vec<_> = std::fs::read_dir(dir.path().join(sub))
            .map(|rd| rd.flatten().map(|e| e.file_name()).collect())
            .unwrap_or_default();
        assert!(entries.is_empty(), "{sub}: {entries:?}");
    }
    stop.send(()).unwrap();
    handle.await.unwrap();
}
