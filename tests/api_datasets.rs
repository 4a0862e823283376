//! Dataset upload, listing, download and deletion over HTTP, and every kind of bad upload refused with
//! nothing left in the store or on disk.
mod common;

use std::collections::BTreeMap;

use common::{expect_error, spawn_app, spawn_app_with, TestApp};
use seakeep::dataset::{self, Compression, Dataset, Response};
use serde_json::Value;

fn tiny_dataset(n: usize, nt: usize) -> Dataset {
    let t: Vec<f64> = (0..nt).map(|i| i as f64 * 0.2).collect();
    let eta: Vec<f32> = (0..n * nt).map(|k| ((k as f32) * 0.37).sin()).collect();
    let heave: Vec<f32> = eta.iter().map(|e| 0.5 * e).collect();
    let mut responses = BTreeMap::new();
    responses.insert(Response::Heave, heave);
    Dataset {
        t,
        eta,
        responses,
        ic: vec![0.0; n * 6],
        hs: vec![5.5; n],
        tz: vec![13.5; n],
        seed: (0..n as i64).collect(),
        split: None,
    }
}

/// Files under the data directory's datasets/ and tmp/ folders.
fn stored_files(app: &TestApp) -> Vec<String> {
    let mut out = Vec::new();
    for sub in ["datasets", "tmp"] {
        if let Ok(rd) = std::fs::read_dir(app.dir.path().join(sub)) {
            out.extend(
                rd.flatten()
                    .map(|e| format!("{sub}/{}", e.file_name().to_string_lossy())),
            );
        }
    }
    out
}

async fn dataset_count(app: &TestApp) -> usize {
    let v: Value = app.get_json("/v1/datasets").await;
    v["items"].as_array().unwrap().len()
}

#[tokio::test]
async fn upload_get_list_download_delete() {
    let app = spawn_app().await;
    let ds = tiny_dataset(3, 50);
    let bytes = dataset::npz_bytes(&ds, Compression::Deflated).unwrap();
    let r = app
        .client
        .post(app.url("/v1/datasets?name=tiny"))
        .header("content-type", "application/octet-stream")
        .body(bytes)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let created: Value = r.json().await.unwrap();
    let id = created["id"].as_str().unwrap().to_string();
    assert_eq!(created["name"], "tiny");
    assert_eq!(created["status"], "ready");
    assert_eq!(created["format"], "npz");
    assert_eq!(created["summary"]["n"], 3);
    assert_eq!(created["summary"]["nt"], 50);
    assert_eq!(
        created["summary"]["responses"],
        serde_json::json!(["heave"])
    );

    let got: Value = app.get_json(&format!("/v1/datasets/{id}")).await;
    assert_eq!(got["sha256"], created["sha256"]);
    assert_eq!(dataset_count(&app).await, 1);

    let downloaded = app
        .get(&format!("/v1/datasets/{id}/download"))
        .await
        .bytes()
        .await
        .unwrap();
    assert_eq!(
        dataset::summary::sha256_hex(&downloaded),
        created["sha256"].as_str().unwrap()
    );
    let back = dataset::read_bytes(&downloaded, dataset::Format::Npz).unwrap();
    assert_eq!(back, ds, "the stored dataset is the uploaded one");

    let r = app.delete(&format!("/v1/datasets/{id}")).await;
    assert_eq!(r.status(), 200);
    assert_eq!(dataset_count(&app).await, 0);
    assert!(stored_files(&app).is_empty(), "{:?}", stored_files(&app));
    let r = app.get(&format!("/v1/datasets/{id}")).await;
    expect_error(r, 404, "not_found").await;
}

#[tokio::test]
async fn csv_and_json_uploads_are_stored_as_the_same_dataset() {
    let app = spawn_app().await;
    let ds = tiny_dataset(2, 20);
    for format in [dataset::Format::Csv, dataset::Format::Json] {
        let bytes = dataset::to_bytes(&ds, format).unwrap();
        let r = app
            .post_bytes(&format!("/v1/datasets?format={}", format.name()), bytes)
            .await;
        assert_eq!(r.status(), 201, "{format:?}");
        let v: Value = r.json().await.unwrap();
        assert_eq!(v["format"], format.name());
        assert_eq!(v["summary"]["n"], 2);
    }
}

#[tokio::test]
async fn bad_uploads_get_4xx_and_leave_nothing_behind() {
    let app = spawn_app_with(|c| c.max_upload_bytes = 64 * 1024).await;
    let mut nan = tiny_dataset(2, 20);
    nan.eta[25] = f32::NAN;
    let nan_json = serde_json::to_vec(&serde_json::json!({
        "t": nan.t, "eta": [nan.eta[..20].iter().map(|v| *v as f64).collect::<Vec<_>>(),
                           nan.eta[20..].iter().map(|v| if v.is_nan() { Value::Null } else { Value::from(*v as f64) }).collect::<Vec<_>>()],
        "heave": [vec![0.0; 20], vec![0.0; 20]]
    }))
    .unwrap();
    let mut short = tiny_dataset(2, 20);
    short
        .responses
        .get_mut(&Response::Heave)
        .unwrap()
        .truncate(30);
    let cases: Vec<(&str, Vec<u8>, &str, u16, &str)> = vec![
        (
            "garbage bytes",
            vec![0xde, 0xad, 0xbe, 0xef, 0x00, 0x01],
            "",
            415,
            "unsupported_media_type",
        ),
        (
            "truncated npz",
            {
                let b = dataset::npz_bytes(&tiny_dataset(2, 20), Compression::Stored).unwrap();
                b[..b.len() / 2].to_vec()
            },
            "",
            422,
            "invalid_input",
        ),
        (
            "malformed json",
            b"{\"t\": [0, 0.2], \"eta\": [[1, 2]".to_vec(),
            "",
            422,
            "invalid_input",
        ),
        ("null (NaN) in json", nan_json, "", 422, "invalid_input"),
        ("empty body", Vec::new(), "", 400, "bad_request"),
        (
            "too large",
            vec![b'1'; 100 * 1024],
            "",
            413,
            "payload_too_large",
        ),
        (
            "unknown format name",
            b"x".to_vec(),
            "format=xlsx",
            400,
            "bad_request",
        ),
        (
            "bad response name",
            b"x".to_vec(),
            "response=yaw",
            400,
            "bad_request",
        ),
    ];
    for (what, body, query, status, code) in cases {
        let r = app.post_bytes(&format!("/v1/datasets?{query}"), body).await;
        let msg = expect_error(r, status, code).await;
        assert!(!msg.is_empty(), "{what}");
        assert_eq!(dataset_count(&app).await, 0, "{what}: no row");
        assert!(
            stored_files(&app).is_empty(),
            "{what}: no files, found {:?}",
            stored_files(&app)
        );
    }
    let r = app
        .client
        .post(app.url("/v1/datasets"))
        .header("content-type", "multipart/form-data; boundary=x")
        .body("--x--")
        .send()
        .await
        .unwrap();
    let msg = expect_error(r, 415, "unsupported_media_type").await;
    assert!(msg.contains("--data-binary"), "{msg}");
    // what `curl --data-binary @file.npz` sends: the raw file under curl's default content type
    let r = app
        .client
        .post(app.url("/v1/datasets?name=curl-default"))
        .header("content-type", "application/x-www-form-urlencoded")
        .body(dataset::npz_bytes(&tiny_dataset(2, 20), Compression::Stored).unwrap())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201, "{}", r.text().await.unwrap());
    assert_eq!(dataset_count(&app).await, 1);
    let r = app
        .post_bytes(
            "/v1/datasets?name=%07bell",
            dataset::npz_bytes(&tiny_dataset(1, 10), Compression::Stored).unwrap(),
        )
        .await;
    expect_error(r, 400, "bad_request").await;
    assert_eq!(dataset_count(&app).await, 1, "only the curl-default upload");
}

#[tokio::test]
async fn unknown_dataset_ids_are_404() {
    let app = spawn_app().await;
    for path in ["/v1/datasets/nope", "/v1/datasets/nope/download"] {
        let r = app.get(path).await;
        expect_error(r, 404, "not_found").await;
    }
    let r = app.delete("/v1/datasets/nope").await;
    expect_error(r, 404, "not_found").await;
}

#[tokio::test]
async fn records_of_a_dataset_list_by_split_and_return_their_arrays() {
    let app = spawn_app().await;
    let mut ds = tiny_dataset(6, 20);
    ds.split = Some(vec![0, 0, 0, 1, 2, 2]);
    let id = app
        .upload(
            dataset::npz_bytes(&ds, dataset::Compression::Stored).unwrap(),
            "split",
        )
        .await;
    let test: Value = app
        .get_json(&format!("/v1/datasets/{id}/records?split=test"))
        .await;
    assert_eq!(test["total"], 2);
    assert_eq!(test["split_source"], "dataset");
    let idx: Vec<u64> = test["items"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| i["index"].as_u64().unwrap())
        .collect();
    assert_eq!(idx, vec![4, 5]);
    let paged: Value = app
        .get_json(&format!("/v1/datasets/{id}/records?offset=2&limit=3"))
        .await;
    assert_eq!(paged["total"], 6);
    assert_eq!(paged["items"][0]["index"], 2);
    assert_eq!(paged["items"].as_array().unwrap().len(), 3);

    let rec: Value = app.get_json(&format!("/v1/datasets/{id}/records/5")).await;
    assert_eq!(rec["split"], "test");
    let eta: Vec<f32> = rec["eta"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect();
    assert_eq!(eta, ds.row(&ds.eta, 5));
    assert_eq!(rec["t"].as_array().unwrap().len(), 20);
    assert_eq!(rec["ic"].as_array().unwrap().len(), 6);
    for name in ds.responses.keys().map(|r| r.name()) {
        assert_eq!(
            rec["responses"][name].as_array().unwrap().len(),
            20,
            "{name}"
        );
    }

    for (path, status, code, says) in [
        (
            "records?split=holdout",
            400,
            "bad_request",
            "split must be train, validation or test",
        ),
        (
            "records?limit=0",
            400,
            "bad_request",
            "limit must be between 1 and 1000",
        ),
        ("records/x", 400, "bad_request", "non-negative integer"),
        ("records/6", 404, "not_found", "has 6 records; no record 6"),
    ] {
        let r = app.get(&format!("/v1/datasets/{id}/{path}")).await;
        let msg = expect_error(r, status, code).await;
        assert!(msg.contains(says), "{path}: {msg}");
    }
}
