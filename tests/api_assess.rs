//! Extreme-tension assessment over HTTP: a job that synthesises the simulator's waves for each seed,
//! predicts line #1 tension window by window and returns short-term statistics; checked against the
//! simulator run here on the same seeds and against the windowed prediction recomputed here through
//! the model's own predict route. Bad requests are refused by name.
mod common;

use common::twin::{create_platform_id, floats, four_response_npz, train};
use common::{expect_error, spawn_app, wait_for_job, TestApp};
use seakeep::jobs::extremes::tension_statistics;
use seakeep::jobs::long_sea;
use seakeep::sea::SpectrumOptions;
use serde_json::{json, Value};

const NT: usize = 64;

/// The model's prediction over a long record: the first window whole, then windows every NT / 2
/// samples, each giving its last samples (as the assessment documents it).
async fn windowed(app: &TestApp, model: &str, eta: &[f32]) -> Vec<f64> {
    let len = eta.len();
    let mut out = vec![0.0f64; len];
    let mut end = NT;
    let mut prev = 0;
    loop {
        let v: Value = app
            .post_for_json(
                &format!("/v1/models/{model}/predict"),
                &json!({"eta": &eta[end - NT..end]}),
            )
            .await;
        let p = floats(&v["prediction"]);
        let keep = end - prev;
        for j in 0..keep {
            out[end - keep + j] = p[NT - keep + j] as f64;
        }
        if end == len {
            return out;
        }
        prev = end;
        end = (end + NT / 2).min(len);
    }
}

#[tokio::test]
async fn an_assessment_gives_the_tension_extremes_and_the_simulators_on_the_same_seeds() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, false, 8), "twin")
        .await;
    let tension = train(&app, &ds, "tension", "fno").await;
    let heave = train(&app, &ds, "heave", "fno").await;
    let pid = create_platform_id(
        &app,
        json!({"models": {"tension": tension, "heave": heave}}),
    )
    .await;

    let (hs, tz, duration, seeds) = (6.0, 10.0, 1200.0, [11u64, 12, 13]);
    let r = app
        .post_json(
            &format!("/v1/platforms/{pid}/assess"),
            &json!({"hs": hs, "tz": tz, "duration_s": duration, "seeds": seeds,
                    "fraction": 0.3, "compare_simulator": true}),
        )
        .await;
    assert_eq!(r.status(), 202);
    let job: Value = r.json().await.unwrap();
    assert_eq!(job["kind"], "assess");
    let done = wait_for_job(&app, job["id"].as_str().unwrap(), 300).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    assert!((done["progress"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    let result = &done["result"];
    assert_eq!(result["threshold_kn"], 0.3 * 7200.0);
    assert_eq!(
        result["statistics"]["most_probable_maximum_method"],
        "weibull-peaks"
    );

    // The simulator here, on the same seeds and the same long wave grid.
    let sim = long_sea::simulator_for(duration).unwrap();
    let spectrum = SpectrumOptions::default();
    let mut truth = Vec::new();
    let mut predicted = Vec::new();
    for seed in seeds {
        let rec = long_sea::simulated_record(&sim, hs, tz, seed, &spectrum).unwrap();
        let eta = long_sea::wave_elevation(&sim, hs, tz, seed, &spectrum).unwrap();
        assert_eq!(eta, rec.eta_m, "the synthesised waves are the simulator's");
        let eta32: Vec<f32> = eta.iter().map(|v| *v as f32).collect();
        predicted.push(windowed(&app, &tension, &eta32).await);
        truth.push(rec.tension_kn);
    }
    let simulated = tension_statistics(&truth, 0.3 * 7200.0);
    let sim_json = serde_json::to_value(&simulated).unwrap();
    assert_eq!(
        result["simulator"], sim_json,
        "the job's simulator statistics are the simulator's"
    );
    let mine = tension_statistics(&predicted, 0.3 * 7200.0);
    let got = result["statistics"]["maximum_kn"].as_f64().unwrap();
    assert!(
        (got - mine.maximum_kn).abs() <= 1e-4 * mine.maximum_kn.abs(),
        "{got} vs {}",
        mine.maximum_kn
    );
    for (i, m) in mine.seed_maxima_kn.iter().enumerate() {
        let g = result["statistics"]["seed_maxima_kn"][i].as_f64().unwrap();
        assert!((g - m).abs() <= 1e-4 * m.abs(), "seed {i}: {g} vs {m}");
    }
    let d = &result["difference"]["maximum_kn"];
    assert!((d["difference"].as_f64().unwrap() - (got - simulated.maximum_kn)).abs() < 1e-6);
    // A physical sanity check of the reference: the simulated line stays taut about its pretension.
    assert!(
        simulated.mean_kn > 500.0 && simulated.maximum_kn > simulated.mean_kn,
        "{simulated:?}"
    );
    // 20 minutes of three seeds hold enough peaks for the Weibull fit; its MPM lies above the mean,
    // and the exceedance probability is a probability.
    let mpm = simulated
        .most_probable_maximum_kn
        .expect("a Weibull fit of the peaks");
    assert!(
        mpm > simulated.mean_kn && mpm < simulated.mean_kn + 20.0 * simulated.std_kn,
        "{simulated:?}"
    );
    let p = simulated.exceedance_probability.unwrap();
    assert!((0.0..=1.0).contains(&p));
}

#[tokio::test]
async fn bad_assessments_are_refused_by_name() {
    let app = spawn_app().await;
    let ds = app
        .upload(four_response_npz(20, NT, false, 9), "twin")
        .await;
    let heave = train(&app, &ds, "heave", "fno").await;
    let tension = train(&app, &ds, "tension", "fno").await;
    let only_heave = create_platform_id(&app, json!({"models": {"heave": heave}})).await;
    let with_tension = create_platform_id(&app, json!({"models": {"tension": tension}})).await;
    let post = |pid: &str, body: Value| {
        let app = &app;
        let url = format!("/v1/platforms/{pid}/assess");
        async move { app.post_json(&url, &body).await }
    };
    let m = expect_error(
        post(&only_heave, json!({"hs": 5.0, "tz": 9.0})).await,
        422,
        "invalid_input",
    )
    .await;
    assert!(m.contains("no tension model"), "{m}");
    for (body, needle) in [
        (json!({"hs": -1.0, "tz": 9.0}), "hs"),
        (
            json!({"hs": 5.0, "tz": 9.0, "duration_s": 5.0}),
            "duration_s",
        ),
        (
            json!({"hs": 5.0, "tz": 9.0, "duration_s": 1e6}),
            "duration_s",
        ),
        (json!({"hs": 5.0, "tz": 9.0, "seeds": []}), "seeds"),
        (json!({"hs": 5.0, "tz": 9.0, "fraction": 0.0}), "fraction"),
        (json!({"hs": 5.0, "tz": 9.0, "mbl_kn": -3.0}), "mbl_kn"),
        (json!({"hs": 5.0, "tz": 9.0, "gusts": 1}), "unknown field"),
        (json!({"tz": 9.0}), "hs"),
    ] {
        let m = expect_error(
            post(&with_tension, body.clone()).await,
            422,
            "invalid_input",
        )
        .await;
        assert!(m.to_lowercase().contains(needle), "{body}: {m}");
    }
    expect_error(
        post("nope", json!({"hs": 5.0, "tz": 9.0})).await,
        404,
        "not_found",
    )
    .await;
}
