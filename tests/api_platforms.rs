//! Platforms over HTTP: bundle one model per response, predict every response at once (equal to each
//! model's own prediction), serve the platform through the Open Inference Protocol, refuse models that
//! do not fit together, and keep models of a platform from being deleted under it.
mod common;

use common::twin::{assert_close, floats, four_response_npz, platform_of, train};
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
    let r = app
        .post_json(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": eta}),
        )
        .await;
    assert_eq!(r.status(), 200);
    let out: Value = r.json().await.unwrap();
    assert_eq!(out["records"], 1);
    assert_eq!(out["t"].as_array().unwrap().len(), NT);
    assert!((out["t"][NT - 1].as_f64().unwrap() - 0.2 * (NT - 1) as f64).abs() < 1e-9);
    for r in all {
        let own: Value = app
            .post_json(
                &format!("/v1/models/{}/predict", models[r]),
                &json!({"eta": eta}),
            )
            .await
            .json()
            .await
            .unwrap();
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
        .post_json(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": [eta, eta2]}),
        )
        .await
        .json()
        .await
        .unwrap();
    assert_eq!(batch["records"], 2);
    let single: Value = app
        .post_json(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": eta2}),
        )
        .await
        .json()
        .await
        .unwrap();
    for r in all {
        assert_close(
            &floats(&batch["responses"][r]["prediction"][1]),
            &floats(&single["responses"][r]["prediction"]),
            r,
        );
    }

    // Open Inference Protocol: the platform is a model with one output per response.
    let meta = app.get_json("/v2/models/semisub-twin").await;
    let outputs: Vec<&str> = meta["outputs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["name"].as_str().unwrap())
        .collect();
    assert_eq!(outputs, ["surge", "heave", "pitch", "tension"]);
    assert_eq!(
        app.get_json("/v2/models/semisub-twin/ready").await["ready"],
        true
    );
    let infer: Value = app
        .post_json(
            "/v2/models/semisub-twin/infer",
            &json!({"inputs": [{"name": "eta", "shape": [1, NT], "datatype": "FP32", "data": eta}]}),
        )
        .await
        .json()
        .await
        .unwrap();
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
    let m = expect_error(
        app.post_json(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": short}),
        )
        .await,
        422,
        "invalid_input",
    )
    .await;
    assert!(
        m.contains(&format!("{}", NT - 1)) && m.contains(&NT.to_string()),
        "{m}"
    );
    let m = expect_error(
        app.post_json(
            &format!("/v1/platforms/{pid}/predict"),
            &json!({"eta": eta, "x": 1}),
        )
        .await,
        422,
        "invalid_input",
    )
    .await;
    assert!(m.contains("unknown field"), "{m}");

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

    let create = |models: Value| {
        let app = &app;
        async move {
            app.post_json("/v1/platforms", &json!({"models": models}))
                .await
        }
    };
    let m = expect_error(
        create(json!({"heave": heave, "surge": surge_short})).await,
        422,
        "invalid_input",
    )
    .await;
    assert!(
        m.contains("nt") && m.contains(&surge_short) && m.contains("32") && m.contains("64"),
        "{m}"
    );
    let m = expect_error(
        create(json!({"heave": heave, "pitch": pitch_varying})).await,
        422,
        "invalid_input",
    )
    .await;
    assert!(
        m.contains("initial-condition") && m.contains(&pitch_varying),
        "{m}"
    );
    let m = expect_error(create(json!({"surge": heave})).await, 422, "invalid_input").await;
    assert!(m.contains("predicts heave, not surge"), "{m}");
    let m = expect_error(create(json!({"roll": heave})).await, 422, "invalid_input").await;
    assert!(m.contains("models.roll"), "{m}");
    let m = expect_error(
        create(json!({"heave": "no-such-model"})).await,
        422,
        "invalid_input",
    )
    .await;
    assert!(m.contains("no-such-model"), "{m}");
    let m = expect_error(create(json!({})).await, 422, "invalid_input").await;
    assert!(m.contains("at least one model"), "{m}");
    // Nothing half-made was kept.
    assert_eq!(app.get_json("/v1/platforms").await["items"], json!([]));

    // A varying-IC platform needs ic, as its models do.
    let r = app
        .post_json(
            "/v1/platforms",
            &json!({"models": {"pitch": pitch_varying}}),
        )
        .await;
    assert_eq!(r.status(), 201);
    let pid = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_string();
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
