//! Platforms over HTTP: bundle one model per response, predict every response at once (equal to each
//! model's own prediction), serve the platform through the Open Inference Protocol, refuse models that
//! do not fit together, and keep models of a platform from being deleted under it.
mod common;

use common::twin::{
    assert_close, create_platform_id, floats, four_response_npz, output_names, platform_of, train,
};
use common::{expect_error, spawn_app};
use serde_json::{json, Value};

const NT: usize = 64;

#[tokio::test]
async fn a_platform_predicts_every_response_as_its_models_do() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, false, 1), "twin")
        .await;
    let all = ["surge", "heave", "pitch", "tension"];
    let (pid, models) = platform_of(&app, &ds, &all, "fno").await;

    let view = app.get_json(&format!("/v1/platforms/{pid}")).await;
    assert_eq!(view["nt"], NT);
    assert_eq!(view["varying_ic"], false);
    assert!((view["dt"].as_f64().unwrap() - 0.2).abs() < 1e-12);
    for (r, unit) in [
        ("surge", "m"),
        ("heave", "m"),
        ("pitch", "deg"),
        ("tension", "kN"),
    ] {
        assert_eq!(view["responses"][r]["unit"], unit);
        assert_eq!(view["responses"][r]["model_ids"][0], models[r]);
    }
    let list = app.get_json("/v1/platforms").await;
    assert_eq!(list["items"].as_array().unwrap().len(), 1);
    assert_eq!(list["items"][0]["id"], pid);

    // One record: every response, each equal to its model's own prediction.
    let eta: Vec<f32> = (0..NT).map(|i| (i as f32 * 0.3).sin()).collect();
    let out = app
        .post_ok(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": eta}),
        )
        .await;
    assert_eq!(out["records"], 1);
    assert_eq!(out["t"].as_array().unwrap().len(), NT);
    assert!((out["t"][NT - 1].as_f64().unwrap() - 0.2 * (NT - 1) as f64).abs() < 1e-9);
    for r in all {
        let own: Value = app
            .post_for_json(
                &format!("/v1/models/{}/predict", models[r]),
                &json!({"eta": eta}),
            )
            .await;
        assert_close(
            &floats(&out["responses"][r]["prediction"]),
            &floats(&own["prediction"]),
            r,
        );
        assert_eq!(out["responses"][r]["unit"], own["unit"]);
    }

    // A batch of two: arrays of arrays, the second record's answer equal to its single prediction.
    let eta2: Vec<f32> = eta.iter().map(|v| -0.5 * v).collect();
    let batch: Value = app
        .post_for_json(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": [eta, eta2]}),
        )
        .await;
    assert_eq!(batch["records"], 2);
    let single: Value = app
        .post_for_json(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": eta2}),
        )
        .await;
    for r in all {
        assert_close(
            &floats(&batch["responses"][r]["prediction"][1]),
            &floats(&single["responses"][r]["prediction"]),
            r,
        );
    }

    // Open Inference Protocol: the platform is a model with one output per response.
    let meta = app.get_json("/v2/models/semisub-twin").await;
    assert_eq!(output_names(&meta), ["surge", "heave", "pitch", "tension"]);
    assert_eq!(
        app.get_json("/v2/models/semisub-twin/ready").await["ready"],
        true
    );
    let infer: Value = app.post_for_json("/v2/models/semisub-twin/infer", &json!({"inputs": [{"name": "eta", "shape": [1, NT], "datatype": "FP32", "data": eta}]})).await;
    assert_eq!(infer["model_version"], pid);
    for o in infer["outputs"].as_array().unwrap() {
        let name = o["name"].as_str().unwrap();
        assert_eq!(o["shape"], json!([1, NT]));
        assert_close(
            &floats(&o["data"]),
            &floats(&out["responses"][name]["prediction"]),
            name,
        );
    }

    // Bad input is named.
    let short = vec![0.0f32; NT - 1];
    for (body, needles) in [
        (
            json!({"eta": short}),
            vec![format!("{}", NT - 1), NT.to_string()],
        ),
        (
            json!({"eta": eta, "x": 1}),
            vec!["unknown field".to_string()],
        ),
    ] {
        let r = app
            .post_json(&format!("/v1/platforms/{pid}/predict"), &body)
            .await;
        let m = expect_error(r, 422, "invalid_input").await;
        for needle in &needles {
            assert!(m.contains(needle.as_str()), "{body}: {m}");
        }
    }

    // A model of a platform cannot be deleted; the platform can, and then the model.
    let m = expect_error(
        app.delete(&format!("/v1/models/{}", models["heave"])).await,
        409,
        "conflict",
    )
    .await;
    assert!(m.contains(&pid), "{m}");
    let r = app.delete(&format!("/v1/platforms/{pid}")).await;
    assert_eq!(r.status(), 200);
    expect_error(
        app.get(&format!("/v1/platforms/{pid}")).await,
        404,
        "not_found",
    )
    .await;
    let r = app.delete(&format!("/v1/models/{}", models["heave"])).await;
    assert_eq!(r.status(), 200);
}

#[tokio::test]
async fn models_that_do_not_fit_together_are_refused_by_name() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, false, 2), "zero")
        .await;
    let short = app
        .upload(four_response_npz(20, 32, false, 3), "short")
        .await;
    let varying = app
        .upload(four_response_npz(20, NT, true, 4), "varying")
        .await;
    let heave = train(&app, &ds, "heave", "fno").await;
    let surge_short = train(&app, &short, "surge", "fno").await;
    let pitch_varying = train(&app, &varying, "pitch", "fno").await;

    let cases: [(Value, Vec<&str>); 6] = [
        (
            json!({"heave": heave, "surge": surge_short}),
            vec!["nt", surge_short.as_str(), "32", "64"],
        ),
        (
            json!({"heave": heave, "pitch": pitch_varying}),
            vec!["initial-condition", pitch_varying.as_str()],
        ),
        (json!({"surge": heave}), vec!["predicts heave, not surge"]),
        (json!({"roll": heave}), vec!["models.roll"]),
        (json!({"heave": "no-such-model"}), vec!["no-such-model"]),
        (json!({}), vec!["at least one model"]),
    ];
    for (models, needles) in cases {
        let r = app
            .post_json("/v1/platforms", &json!({"models": models}))
            .await;
        let m = expect_error(r, 422, "invalid_input").await;
        for needle in needles {
            assert!(m.contains(needle), "{models}: {m}");
        }
    }
    // Nothing half-made was kept.
    assert_eq!(app.get_json("/v1/platforms").await["items"], json!([]));

    // A varying-IC platform needs ic, as its models do.
    let pid = create_platform_id(&app, json!({"models": {"pitch": pitch_varying}})).await;
    let eta = vec![0.1f32; NT];
    let m = expect_error(
        app.post_json(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": eta}),
        )
        .await,
        422,
        "invalid_input",
    )
    .await;
    assert!(m.contains("ic"), "{m}");
    let r = app
        .post_json(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": eta, "ic": [0.1, 0.0, 0.5, 0.0, 0.0, 0.0]}),
        )
        .await;
    assert_eq!(r.status(), 200);
}
