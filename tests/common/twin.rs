//! Helpers for the digital-twin tests: a small dataset holding all four responses, models trained on it
//! over HTTP, and a platform made of them.

use std::collections::BTreeMap;

use serde_json::{json, Value};

use super::{wait_for_job, TestApp};
use seakeep::dataset::{Dataset, Format, Response};

/// `n` records of `nt` points at dt = 0.2 s holding every response, 60/20/20 split. The responses are
/// smoothed, scaled copies of eta plus noise (learnable, not physics); `varying` gives non-zero initial
/// conditions.
pub fn four_response_npz(n: usize, nt: usize, varying: bool, seed: u64) -> Vec<u8> {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let eta: Vec<f32> = (0..n * nt).map(|_| rng.gen_range(-2.0..2.0)).collect();
    let mut responses = BTreeMap::new();
    for (k, r) in Response::ALL.into_iter().enumerate() {
        let gain = [0.5f32, 0.3, 1.5, 40.0][k];
        let offset = [0.0f32, 0.0, 0.0, 1500.0][k];
        let mut v = vec![0.0f32; n * nt];
        for rec in 0..n {
            let mut state = 0.0f32;
            for i in 0..nt {
                state = 0.8 * state + 0.2 * eta[rec * nt + i];
                v[rec * nt + i] = offset + gain * state + rng.gen_range(-0.01..0.01) * gain;
            }
        }
        responses.insert(r, v);
    }
    let ic = if varying {
        (0..n * 6).map(|_| rng.gen_range(-0.5..0.5)).collect()
    } else {
        vec![0.0; n * 6]
    };
    let ds = Dataset {
        t: (0..nt).map(|i| i as f64 * 0.2).collect(),
        eta,
        responses,
        ic,
        hs: vec![3.5; n],
        tz: vec![8.5; n],
        seed: (0..n as i64).collect(),
        split: Some((0..n).map(|i| [0u8, 0, 0, 1, 2][i % 5]).collect()),
    };
    seakeep::dataset::to_bytes(&ds, Format::Npz).expect("dataset")
}

/// Trains `kind` (small preset, `epochs`) for `response` on the dataset and returns the job's result.
pub async fn train_job(
    app: &TestApp,
    dataset_id: &str,
    response: &str,
    kind: &str,
    trials: usize,
) -> Value {
    let r = app
        .post_json(
            "/v1/jobs",
            &json!({"dataset_id": dataset_id, "response": response, "model": kind,
                    "preset": "small", "epochs": 2, "seed": 3, "trials": trials}),
        )
        .await;
    assert_eq!(r.status(), 202, "training job refused");
    let job: Value = r.json().await.unwrap();
    let done = wait_for_job(app, job["id"].as_str().unwrap(), 300).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    done
}

/// Trains one model and returns its id.
pub async fn train(app: &TestApp, dataset_id: &str, response: &str, kind: &str) -> String {
    let done = train_job(app, dataset_id, response, kind, 1).await;
    done["result"]["trials"][0]["model_id"]
        .as_str()
        .expect("model id")
        .to_string()
}

/// A platform of one model per response in `responses`; returns (platform id, response → model id).
pub async fn platform_of(
    app: &TestApp,
    dataset_id: &str,
    responses: &[&str],
    kind: &str,
) -> (String, BTreeMap<String, String>) {
    let mut models = BTreeMap::new();
    for r in responses {
        models.insert(r.to_string(), train(app, dataset_id, r, kind).await);
    }
    let r = app
        .post_json(
            "/v1/platforms",
            &json!({"name": "semisub-twin", "models": models}),
        )
        .await;
    assert_eq!(
        r.status(),
        201,
        "platform refused: {}",
        r.text().await.unwrap()
    );
    let p: Value = r.json().await.unwrap();
    (p["id"].as_str().unwrap().to_string(), models)
}

/// The values of a JSON array of numbers.
pub fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number") as f32)
        .collect()
}

/// `a` equals `b` to float rounding: libtorch may sum in another order when models run at once.
pub fn assert_close(a: &[f32], b: &[f32], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    let scale = b.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-3);
    let worst = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(
        worst <= 1e-5 * scale,
        "{what}: differ by up to {worst:e} (scale {scale})"
    );
}

/// The last `nt` samples of the zero-padded stream ending at `end` (the window a stream predicts).
pub fn window(record: &[f32], end: usize, nt: usize) -> Vec<f32> {
    (end as i64 - nt as i64..end as i64)
        .map(|i| if i < 0 { 0.0 } else { record[i as usize] })
        .collect()
}

/// A model's own prediction over HTTP of `body` (`{"eta": [...], "ic"?: [...]}`).
pub async fn model_predict(app: &TestApp, model: &str, body: Value) -> Vec<f32> {
    let v: Value = app
        .post_json(&format!("/v1/models/{model}/predict"), &body)
        .await
        .json()
        .await
        .unwrap();
    floats(&v["prediction"])
}
