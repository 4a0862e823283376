//! `--artifacts s3://bucket/prefix` against a real S3-compatible server (moto, tests/s3): an
//! uploaded dataset, a trained model's checkpoint and its training state go to the bucket and not to
//! the data directory; the server reads them back (download, prediction after its cache is gone);
//! deletions remove the objects. An API node and `seakeep worker` processes that share only the
//! bucket and a Postgres store: a worker killed mid-training has its run resumed by another worker
//! with an empty cache from the state mirrored in the bucket. A bucket that cannot be used (nothing
//! listening, no such bucket, credentials refused) stops the start with a message naming it.
use std::process::Command;
use std::time::{Duration, Instant};

use futures_util::TryStreamExt;
use object_store::aws::AmazonS3Builder;
use object_store::ObjectStore;
use serde_json::json;

mod common;
mod postgres;
mod s3;

use common::child::{
    delete, free_port, generate_dataset, get_json, heave_fno_job, post_json, start_child_with_env,
    start_worker, submit, upload, wait_job, ChildServer, Worker,
};
use common::{files_under, finished, sample_npz, train_loss_steps};
use s3::MotoServer;

const BUCKET: &str = "seakeep-artifacts";

/// The bucket seen directly through the S3 API (not through seakeep).
fn bucket(moto: &MotoServer) -> impl ObjectStore {
    AmazonS3Builder::new()
        .with_endpoint(moto.endpoint())
        .with_allow_http(true)
        .with_region("us-east-1")
        .with_bucket_name(BUCKET)
        .with_access_key_id("direct")
        .with_secret_access_key("direct")
        .build()
        .unwrap()
}

/// Every key under `prefix`, with its size, sorted.
async fn objects(moto: &MotoServer, prefix: &str) -> Vec<(String, u64)> {
    let mut all: Vec<(String, u64)> = bucket(moto)
        .list(Some(&prefix.into()))
        .map_ok(|m| (m.location.to_string(), m.size))
        .try_collect()
        .await
        .unwrap();
    all.sort();
    all
}

/// Every key under `prefix`, sorted.
async fn keys(moto: &MotoServer, prefix: &str) -> Vec<String> {
    objects(moto, prefix)
        .await
        .into_iter()
        .map(|(k, _)| k)
        .collect()
}

async fn start_serve(moto: &MotoServer, data_dir: &std::path::Path, extra: &[&str]) -> ChildServer {
    start_child_with_env(data_dir, extra, &moto.env()).await
}

/// A worker with its own artifacts cache (a machine of its own), talking to moto.
fn start_worker_on(
    moto: &MotoServer,
    url: &str,
    artifacts: &str,
    cache: &std::path::Path,
) -> Worker {
    start_worker(
        url,
        artifacts,
        &["--artifacts-cache".as_ref(), cache.as_os_str()],
        &moto.env(),
    )
}

/// The same prediction up to float rounding. The server and this process run the same weights with
/// different thread counts, and libtorch's kernels (oneDNN's chosen for the CPU) then sum in another
/// order: the last bits differ (seen: 1e-7 relative on one CI machine). A checkpoint other than the
/// bucket's would differ by far more than the bound.
fn assert_same_prediction(actual: &[f32], expected: &[f32], what: &str) {
    assert_eq!(actual.len(), expected.len(), "{what}: lengths");
    let scale = expected.iter().fold(0f32, |m, v| m.max(v.abs())).max(1e-6);
    let worst = actual
        .iter()
        .zip(expected)
        .map(|(a, e)| (a - e).abs() / scale)
        .fold(0f32, f32::max);
    assert!(
        worst < 1e-5,
        "{what}: differs by {worst:e} of the largest value\n{actual:?}\n{expected:?}"
    );
}

async fn predict(base: &str, model: &str, eta: &[f32]) -> Vec<f32> {
    let (_, v) = post_json(
        &reqwest::Client::new(),
        format!("{base}/v1/models/{model}/predict"),
        &json!({ "eta": eta }),
    )
    .await;
    v["prediction"]
        .as_array()
        .unwrap_or_else(|| panic!("no prediction: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

#[tokio::test]
async fn datasets_and_checkpoints_live_in_the_bucket() {
    let Some(moto) = s3::start(&[]).await else {
        return;
    };
    moto.create_bucket(BUCKET).await;
    let data = tempfile::tempdir().unwrap();
    let artifacts = format!("s3://{BUCKET}/team-a");
    let server = start_serve(&moto, data.path(), &["--artifacts", &artifacts]).await;
    let client = reqwest::Client::new();

    // An upload becomes one object, the canonical NPZ, with the bytes the server serves back.
    let id = upload(&client, &server.base, "tank", sample_npz(30, 64, 7)).await;
    let key = format!("team-a/datasets/{id}.npz");
    let stored = objects(&moto, "team-a").await;
    assert_eq!(stored.len(), 1, "{stored:?}");
    assert_eq!(stored[0].0, key);
    let object = bucket(&moto)
        .get(&key.as_str().into())
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    let served = client
        .get(format!("{}/v1/datasets/{id}/download", server.base))
        .send()
        .await
        .unwrap()
        .bytes()
        .await
        .unwrap();
    assert_eq!(served, object, "the download is the object");
    let summary = get_json(&client, format!("{}/v1/datasets/{id}", server.base)).await;
    assert_eq!(summary["summary"]["n"], 30, "{summary}");
    let records = get_json(
        &client,
        format!("{}/v1/datasets/{id}/records/3", server.base),
    )
    .await;
    assert_eq!(
        records["eta"].as_array().map(Vec::len),
        Some(64),
        "{records}"
    );

    // Training reads the dataset from the bucket and writes the checkpoint there.
    let job = submit(
        &client,
        &server.base,
        "/v1/jobs",
        &heave_fno_job(&id, 4, Some(3)),
    )
    .await;
    let done = wait_job(&server.base, job["id"].as_str().unwrap(), 300, finished).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let model = done["result"]["trials"][0]["model_id"]
        .as_str()
        .unwrap()
        .to_string();
    let keys = keys(&moto, "team-a").await;
    assert_eq!(
        keys,
        [
            key.clone(),
            format!("team-a/models/{model}/model.json"),
            format!("team-a/models/{model}/weights.safetensors"),
        ],
        "no training state is left once the model is registered"
    );
    // Nothing of it in the data directory, apart from the cache's copy of the checkpoint.
    let local = files_under(data.path());
    assert!(
        local
            .iter()
            .all(|f| f.starts_with("artifacts-cache/") && !f.contains("datasets/")),
        "{local:?}"
    );

    // The served prediction is the library's on the checkpoint taken straight from the bucket.
    let eta: Vec<f32> = (0..64).map(|i| 0.8 * (i as f32 * 0.3).sin()).collect();
    let served = predict(&server.base, &model, &eta).await;
    let direct = tempfile::tempdir().unwrap();
    for name in ["model.json", "weights.safetensors"] {
        let bytes = bucket(&moto)
            .get(&format!("team-a/models/{model}/{name}").as_str().into())
            .await
            .unwrap()
            .bytes()
            .await
            .unwrap();
        std::fs::write(direct.path().join(name), bytes).unwrap();
    }
    let library = seakeep::operators::load_checkpoint(direct.path()).unwrap();
    let expected = seakeep::operators::predict(&library, &eta, 1, None).unwrap();
    assert_same_prediction(&served, &expected, "served vs library");

    // A restart with the cache gone reads the checkpoint from the bucket again.
    drop(server);
    std::fs::remove_dir_all(data.path().join("artifacts-cache")).unwrap();
    let server = start_serve(&moto, data.path(), &["--artifacts", &artifacts]).await;
    let again = predict(&server.base, &model, &eta).await;
    assert_same_prediction(&again, &expected, "after the restart");
    assert!(data
        .path()
        .join(format!(
            "artifacts-cache/models/{model}/weights.safetensors"
        ))
        .is_file());

    // Deleting removes the objects (and the cache's copy).
    let status = delete(&client, format!("{}/v1/models/{model}", server.base)).await;
    assert_eq!(status, 200, "DELETE models/{model}");
    assert_eq!(objects(&moto, "team-a").await.len(), 1);
    assert!(!data
        .path()
        .join(format!("artifacts-cache/models/{model}"))
        .exists());
    let status = delete(&client, format!("{}/v1/datasets/{id}", server.base)).await;
    assert_eq!(status, 200, "DELETE datasets/{id}");
    assert_eq!(objects(&moto, "team-a").await, []);
}

#[tokio::test]
async fn a_worker_resumes_a_killed_workers_run_from_the_bucket() {
    let Some(url) = postgres::fresh_database() else {
        return;
    };
    let Some(moto) = s3::start(&[]).await else {
        return;
    };
    moto.create_bucket(BUCKET).await;
    let artifacts = format!("s3://{BUCKET}/shared");
    // Three machines: no directory in common, only the bucket and the database.
    let (api_dir, cache_1, cache_2) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    let api = start_serve(
        &moto,
        api_dir.path(),
        &["--store", &url, "--workers", "0", "--artifacts", &artifacts],
    )
    .await;
    let mut first = start_worker_on(&moto, &url, &artifacts, cache_1.path());
    let client = reqwest::Client::new();
    let store = seakeep::store::Store::connect(
        &seakeep::store::Location::Postgres(url.clone()),
        api_dir.path(),
    )
    .await
    .unwrap();

    let dataset = generate_dataset(&client, &api.base).await;
    let keys = keys(&moto, "shared/datasets").await;
    assert_eq!(
        keys,
        [format!("shared/datasets/{dataset}.npz")],
        "the worker wrote the generated dataset to the bucket"
    );

    let epochs = 30;
    let job = submit(
        &client,
        &api.base,
        "/v1/jobs",
        &heave_fno_job(&dataset, epochs as u64, Some(4)),
    )
    .await;
    let job = job["id"].as_str().unwrap().to_string();
    let held = wait_job(&api.base, &job, 240, |j| {
        j["state"] == "running" && j["progress"].as_f64().unwrap_or(0.0) > 0.2 || finished(j)
    })
    .await;
    assert_eq!(held["state"], "running", "{held}");
    let run = store.runs_of_job(&job).await.unwrap()[0].id.clone();
    let mirrored = objects(&moto, &format!("shared/runs/{run}")).await;
    assert!(
        mirrored.iter().any(|(k, _)| k.ends_with("/state.json")),
        "the training state is mirrored: {mirrored:?}"
    );
    first.kill();
    let killed_at_ms = chrono::Utc::now().timestamp_millis();
    let _second = start_worker_on(&moto, &url, &artifacts, cache_2.path());

    let done = wait_job(&api.base, &job, 400, finished).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    assert_eq!(store.job(&job).await.unwrap().unwrap().attempts, 2);
    let steps = train_loss_steps(&store, &run).await;
    assert_eq!(
        steps.iter().map(|s| s.0).collect::<Vec<_>>(),
        (1..=epochs).collect::<Vec<i64>>(),
        "every epoch once"
    );
    let kept = steps.iter().filter(|s| s.1 < killed_at_ms).count();
    assert!(
        kept >= 1,
        "no epoch survived the kill: the second worker trained from scratch"
    );
    // The API node predicts with the checkpoint the worker put in the bucket.
    let model = done["result"]["trials"][0]["model_id"].as_str().unwrap();
    let eta: Vec<f32> = (0..1000).map(|i| (i as f32 * 0.05).sin()).collect();
    assert_eq!(predict(&api.base, model, &eta).await.len(), 1000);
    assert_eq!(
        objects(&moto, "shared/runs").await,
        [],
        "the mirrored state goes once the model is registered"
    );
}

/// Runs `seakeep serve` with `env` and `--artifacts artifacts`; it must fail at once, saying `says`.
fn refused_start(env: &[(&str, String)], artifacts: &str, says: &str) {
    let dir = tempfile::tempdir().unwrap();
    let started = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_seakeep"))
        .args(["serve", "--bind", "127.0.0.1:0", "--data-dir"])
        .arg(dir.path())
        .args(["--artifacts", artifacts])
        .envs(env.iter().map(|(k, v)| (k, v)))
        .env("RUST_LOG", "off")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{artifacts}: exited 0");
    assert!(err.contains(says), "{artifacts}: {err}");
    assert!(
        started.elapsed() < Duration::from_secs(60),
        "{artifacts}: took {:?} to fail",
        started.elapsed()
    );
}

#[tokio::test]
async fn a_bucket_that_cannot_be_used_stops_the_start() {
    let Some(moto) = s3::start(&[]).await else {
        return;
    };
    moto.create_bucket(BUCKET).await;
    let env = moto.env();
    refused_start(
        &env,
        "s3://no-such-bucket/x",
        "bucket 'no-such-bucket' does not exist at http://127.0.0.1:",
    );
    refused_start(&env, "s3://Not_A_Bucket/x", "is not an S3 bucket name");
    refused_start(&env, "gs://elsewhere/x", "'gs://' is not supported");
    let nobody = free_port();
    let unreachable: Vec<(&str, String)> = env
        .iter()
        .map(|(k, v)| match *k {
            "AWS_ENDPOINT" => (*k, format!("http://127.0.0.1:{nobody}")),
            _ => (*k, v.clone()),
        })
        .collect();
    refused_start(
        &unreachable,
        &format!("s3://{BUCKET}/x"),
        &format!("cannot reach the artifacts bucket s3://{BUCKET}/x at http://127.0.0.1:{nobody}"),
    );
    // A server that checks credentials (moto with INITIAL_NO_AUTH_ACTION_COUNT=0) refuses keys it
    // never issued.
    let Some(checking) = s3::start(&[("INITIAL_NO_AUTH_ACTION_COUNT", "0")]).await else {
        return;
    };
    refused_start(
        &checking.env(),
        &format!("s3://{BUCKET}/x"),
        "refused the credentials",
    );
}
