//! Helpers for the digital-twin tests: a small dataset holding all four responses, models trained on it
//! over HTTP, and a platform made of them.

use std::collections::BTreeMap;

use serde_json::{json, Value};

use super::{max_abs_diff, model_of, TestApp};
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
    app.run_job(
        json!({"dataset_id": dataset_id, "response": response, "model": kind,
               "preset": "small", "epochs": 2, "seed": 3, "trials": trials}),
    )
    .await
}

/// Trains one model and returns its id.
pub async fn train(app: &TestApp, dataset_id: &str, response: &str, kind: &str) -> String {
    model_of(&train_job(app, dataset_id, response, kind, 1).await)
}

/// One multi-response FNO (small preset, `epochs`) for `responses`; returns the finished job.
pub async fn train_multi(
    app: &TestApp,
    dataset_id: &str,
    responses: &[&str],
    epochs: usize,
) -> Value {
    app.run_job(
        json!({"dataset_id": dataset_id, "responses": responses, "model": "fno",
               "preset": "small", "epochs": epochs, "seed": 3}),
    )
    .await
}

/// Creates a platform of `body` (`{"models": {...}}`, `{"model": M}`, a name); it must be created
/// (201). Returns the platform as the server shows it.
pub async fn create_platform(app: &TestApp, body: Value) -> Value {
    let r = app.post_json("/v1/platforms", &body).await;
    assert_eq!(
        r.status(),
        201,
        "platform refused: {}",
        r.text().await.unwrap()
    );
    r.json().await.unwrap()
}

/// `create_platform`, returning the new platform's id.
pub async fn create_platform_id(app: &TestApp, body: Value) -> String {
    create_platform(app, body).await["id"]
        .as_str()
        .expect("platform id")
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
    let pid = create_platform_id(app, json!({"name": "semisub-twin", "models": models})).await;
    (pid, models)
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
    let worst = max_abs_diff(a, b);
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
    let v = app
        .post_for_json(&format!("/v1/models/{model}/predict"), &body)
        .await;
    floats(&v["prediction"])
}

/// The names of the outputs an Open Inference Protocol model's metadata lists, in order.
pub fn output_names(meta: &Value) -> Vec<&str> {
    meta["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["name"].as_str().unwrap())
        .collect()
}

/// A client's end of a platform's live stream.
pub type Ws =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Opens platform `pid`'s live stream (`query`: "" or "?chunk=…").
pub async fn connect(app: &TestApp, pid: &str, query: &str) -> Ws {
    let url = format!("ws://{}/v1/platforms/{pid}/stream{query}", app.addr);
    let (ws, _) = tokio_tungstenite::connect_async(url)
        .await
        .expect("websocket");
    ws
}

/// The next text frame of the stream, as JSON (within 30 s).
pub async fn next_json(ws: &mut Ws) -> Value {
    use futures_util::StreamExt;
    loop {
        let m = tokio::time::timeout(std::time::Duration::from_secs(30), ws.next())
            .await
            .expect("an answer within 30 s")
            .expect("stream open")
            .expect("frame");
        if let tokio_tungstenite::tungstenite::Message::Text(t) = m {
            return serde_json::from_str(t.as_str()).expect("JSON frame");
        }
    }
}
