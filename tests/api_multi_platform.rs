//! A platform from one multi-response model (`{"model": M}`, or M under any of its responses in
//! `models`): its predictions, the Open Inference Protocol and the live stream give each response the
//! model's own output for it (checked against the model's predictions of the same records and
//! windows); a response two members would answer, or one the model does not predict, is refused
//! with a 422 naming it. An extreme-tension assessment reads tension through the model's tension output.
mod common;

use common::twin::{
    assert_close, connect, create_platform as create, floats, four_response_npz, model_predict,
    next_json, output_names, train, train_multi, window,
};
use common::{expect_error, model_of, spawn_app, wait_for_job, TestApp};
use futures_util::SinkExt;
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::Message;

const NT: usize = 64;

/// A multi-response model's own prediction of `body`, per response.
async fn multi_predict(app: &TestApp, id: &str, body: Value) -> Value {
    app.post_ok(&format!("/v1/models/{id}/predict"), &body)
        .await["responses"]
        .clone()
}

/// Runs an assessment of platform `pid`, which must be accepted and succeed (within 120 s); returns the
/// finished job.
async fn assess(app: &TestApp, pid: &str, body: Value) -> Value {
    let r = app
        .post_json(&format!("/v1/platforms/{pid}/assess"), &body)
        .await;
    assert_eq!(r.status(), 202, "{}", r.text().await.unwrap());
    let job: Value = r.json().await.unwrap();
    let done = wait_for_job(app, job["id"].as_str().unwrap(), 120).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    done
}

fn rows(v: &Value) -> Vec<f32> {
    v.as_array().unwrap().iter().flat_map(floats).collect()
}

#[tokio::test]
async fn a_platform_of_one_multi_response_model_predicts_each_response_through_its_output() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, false, 7), "four")
        .await;
    let multi = model_of(&train_multi(&app, &ds, &["surge", "tension"], 2).await);
    let heave = train(&app, &ds, "heave", "fno").await;

    let p = create(&app, json!({"name": "multi-twin", "model": multi})).await;
    let pid = p["id"].as_str().unwrap().to_string();
    let keys: Vec<&String> = p["responses"].as_object().unwrap().keys().collect();
    assert_eq!(keys, ["surge", "tension"]);
    for r in ["surge", "tension"] {
        assert_eq!(p["responses"][r]["model_ids"], json!([multi]));
        assert_eq!(
            p["responses"][r]["multi_response_model_ids"],
            json!([multi])
        );
    }

    let eta: Vec<Vec<f32>> = (0..2)
        .map(|k| {
            (0..NT)
                .map(|i| ((0.2 + 0.1 * k as f32) * i as f32).sin() * 1.5)
                .collect()
        })
        .collect();
    let own = multi_predict(&app, &multi, json!({"eta": eta})).await;
    let v = app
        .post_ok(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": eta}),
        )
        .await;
    for r in ["surge", "tension"] {
        assert_eq!(v["responses"][r]["model_ids"], json!([multi]));
        assert_close(
            &rows(&v["responses"][r]["prediction"]),
            &rows(&own[r]["prediction"]),
            r,
        );
    }
    assert_eq!(v["responses"]["tension"]["unit"], "kN");

    // the Open Inference Protocol, by the platform's name: one output per response
    let meta = app.get_json("/v2/models/multi-twin").await;
    assert_eq!(output_names(&meta), ["surge", "tension"]);
    let flat: Vec<f32> = eta.iter().flatten().copied().collect();
    let infer = app
        .post_ok(
            "/v2/models/multi-twin/infer",
            &json!({"inputs": [{"name": "eta", "shape": [2, NT], "datatype": "FP32", "data": flat}]}),
        )
        .await;
    for (k, r) in ["surge", "tension"].iter().enumerate() {
        assert_eq!(infer["outputs"][k]["name"], *r);
        assert_close(
            &floats(&infer["outputs"][k]["data"]),
            &rows(&own[*r]["prediction"]),
            r,
        );
    }

    // With a single-response model for a response the multi-response one lacks.
    let mixed = create(&app, json!({"model": multi, "models": {"heave": heave}})).await;
    let keys: Vec<&String> = mixed["responses"].as_object().unwrap().keys().collect();
    assert_eq!(keys, ["heave", "surge", "tension"]);
    assert!(mixed["responses"]["heave"]
        .get("multi_response_model_ids")
        .is_none());
    let v = app
        .post_for_json(
            &format!("/v1/platforms/{}/predict", mixed["id"].as_str().unwrap()),
            &json!({"eta": eta[0]}),
        )
        .await;
    let heave_own = model_predict(&app, &heave, json!({"eta": eta[0]})).await;
    assert_close(
        &floats(&v["responses"]["heave"]["prediction"]),
        &heave_own,
        "heave",
    );
    assert_close(
        &floats(&v["responses"]["surge"]["prediction"]),
        &rows(&own["surge"]["prediction"])[..NT],
        "surge",
    );

    // The multi-response model under one of its responses only: that output.
    let one = create(&app, json!({"models": {"tension": multi}})).await;
    let keys: Vec<&String> = one["responses"].as_object().unwrap().keys().collect();
    assert_eq!(keys, ["tension"]);
    let v = app
        .post_for_json(
            &format!("/v1/platforms/{}/predict", one["id"].as_str().unwrap()),
            &json!({"eta": eta[1]}),
        )
        .await;
    assert_close(
        &floats(&v["responses"]["tension"]["prediction"]),
        &rows(&own["tension"]["prediction"])[NT..],
        "tension alone",
    );

    // Refusals, each naming the problem; nothing is created.
    let before = app.get_json("/v1/platforms").await["items"]
        .as_array()
        .unwrap()
        .len();
    for (body, needle) in [
        (
            json!({"model": multi, "models": {"tension": multi}}),
            "two members cannot answer the same response",
        ),
        (
            json!({"model": multi, "models": {"surge": heave}}),
            "already answers for surge",
        ),
        (
            json!({"models": {"heave": multi}}),
            "predicts surge, tension, not heave",
        ),
        (json!({"model": "no-such-model"}), "names no model"),
        (json!({"models": {}}), "at least one model"),
    ] {
        let r = app.post_json("/v1/platforms", &body).await;
        let msg = expect_error(r, 422, "invalid_input").await;
        assert!(msg.contains(needle), "{body}: {msg}");
    }
    let after = app.get_json("/v1/platforms").await["items"]
        .as_array()
        .unwrap()
        .len();
    assert_eq!(after, before);

    // An assessment reads line #1 tension through the model's tension output (offset 1,500 kN in
    // these data, surge's is 0), and gives the same statistics whichever way the platform names it.
    let tension_only = create(
        &app,
        json!({"name": "multi-tension", "models": {"tension": multi}}),
    )
    .await;
    let mut stats = Vec::new();
    for id in [pid.as_str(), tension_only["id"].as_str().unwrap()] {
        let done = assess(
            &app,
            id,
            json!({"hs": 3.0, "tz": 8.0, "duration_s": 100.0, "seeds": [1, 2]}),
        )
        .await;
        stats.push(done["result"]["statistics"].clone());
    }
    let mean = stats[0]["mean_kn"].as_f64().unwrap();
    assert!((1000.0..2000.0).contains(&mean), "{}", stats[0]);
    assert_eq!(stats[0]["maximum_kn"], stats[1]["maximum_kn"]);
    assert_eq!(stats[0]["std_kn"], stats[1]["std_kn"]);

    // A model in a platform stays.
    let r = app.delete(&format!("/v1/models/{multi}")).await;
    expect_error(r, 409, "conflict").await;
}

#[tokio::test]
async fn a_stream_of_a_multi_response_platform_answers_each_response_of_every_window() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, false, 8), "four")
        .await;
    let multi = model_of(&train_multi(&app, &ds, &["heave", "pitch"], 2).await);
    let p = create(&app, json!({"model": multi})).await;
    let pid = p["id"].as_str().unwrap();
    let mut ws = connect(&app, pid, "").await;
    let hello = next_json(&mut ws).await;
    assert_eq!(hello["type"], "ready");
    assert_eq!(hello["responses"], json!(["heave", "pitch"]));
    let chunk = hello["chunk"].as_u64().unwrap() as usize;
    let record: Vec<f32> = (0..200).map(|i| (i as f32 * 0.21).sin() * 1.5).collect();
    let mut sent = 0;
    for _ in 0..4 {
        let eta = &record[sent..sent + chunk];
        ws.send(Message::Text(json!({"eta": eta}).to_string().into()))
            .await
            .unwrap();
        sent += chunk;
        let answer = next_json(&mut ws).await;
        assert_eq!(answer["type"], "prediction", "{answer}");
        let own = multi_predict(&app, &multi, json!({"eta": window(&record, sent, NT)})).await;
        for r in ["heave", "pitch"] {
            let whole = floats(&own[r]["prediction"]);
            assert_close(
                &floats(&answer["responses"][r]["values"]),
                &whole[NT - chunk..],
                r,
            );
        }
    }
}

/// A varying-IC assessment through one model of all four responses: each window runs the model once
/// for every response, and tension is read from its own output, not from the output another response
/// filled the window's prediction with (tension's offset is 1,500 kN, surge's 0). One window (from
/// rest): a 2-epoch model's later windows start from its own motions and need not stay bounded.
#[tokio::test]
async fn a_varying_ic_assessment_reads_every_response_of_one_multi_response_model() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, true, 11), "four-varying")
        .await;
    let multi = model_of(&train_multi(&app, &ds, &["surge", "heave", "pitch", "tension"], 2).await);
    let p = create(&app, json!({"name": "varying-twin", "model": multi})).await;
    let done = assess(
        &app,
        p["id"].as_str().unwrap(),
        json!({"hs": 3.0, "tz": 8.0, "duration_s": NT as f64 * 0.2, "seeds": [1]}),
    )
    .await;
    assert_eq!(done["result"]["window"]["nt"], NT);
    let stats = &done["result"]["statistics"];
    let mean = stats["mean_kn"].as_f64().unwrap();
    assert!((1000.0..2000.0).contains(&mean), "{stats}");
}
