//! The ceiling (`sea::ceiling`): a record simulated a second time with another future, the waves after
//! its end redrawn given the record. What may change, and what may not:
//! - eta within the record: not at all, up to the band-limiting of the splice (< 1e-3 of its norm);
//! - the response in the record's first 150 s: only by the splice's band-limiting (a few 1e-3), while
//!   its last 10 s change ten times more: the excitation's non-causal reach is felt at the end;
//! - the measured ceiling: a skill just below 1 for heave and pitch of a zero-IC sea, finite everywhere.
mod common;

use seakeep::dataset::Response;
use seakeep::sea::ceiling::ceiling;
use seakeep::sea::{InitialConditions, Simulator, SpectrumOptions};

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    norm(&d) / norm(a)
}

#[test]
fn another_future_changes_only_the_end_of_a_record() {
    let sim = Simulator::mss_default().unwrap();
    let spectrum = SpectrumOptions::default();
    let zero = InitialConditions::Zero;
    let a = sim.record(3.5, 8.5, 5, zero, &spectrum).unwrap();
    let b = sim
        .record_with_other_future(3.5, 8.5, 5, 6, zero, &spectrum)
        .unwrap();
    let eta = rel_diff(&a.eta_m, &b.eta_m);
    assert!(eta < 1e-3, "eta in the record changed by {eta}");
    let nt = a.heave_m.len();
    let early = 750; // 150 s
    for (name, ya, yb) in [
        ("heave", &a.heave_m, &b.heave_m),
        ("pitch", &a.pitch_deg, &b.pitch_deg),
    ] {
        // the first 150 s change only through the splice's band-limiting (2-3e-3 of the norm: eta's
        // 3e-4 change, near heave's and pitch's resonances), the last 10 s by ten times more
        let head = rel_diff(&ya[..early], &yb[..early]);
        assert!(head < 5e-3, "{name}: the first 150 s changed by {head}");
        let tail = rel_diff(&ya[nt - 50..], &yb[nt - 50..]);
        assert!(
            tail > 5.0 * head && tail > 1e-2,
            "{name}: the last 10 s should feel the future ({tail} vs {head} early)"
        );
    }
    // a different `other` seed is a different future
    let c = sim
        .record_with_other_future(3.5, 8.5, 5, 7, zero, &spectrum)
        .unwrap();
    assert!(rel_diff(&b.heave_m[nt - 50..], &c.heave_m[nt - 50..]) > 1e-3);
}

#[test]
fn the_ceiling_of_a_zero_ic_sea_is_just_below_one() {
    let sim = Simulator::mss_default().unwrap();
    let c = ceiling(
        &sim,
        3.5,
        8.5,
        6,
        1,
        InitialConditions::Zero,
        &SpectrumOptions::default(),
    )
    .unwrap();
    assert_eq!(c.records, 6);
    assert!(c.eta_change < 1e-3, "{}", c.eta_change);
    assert_eq!(c.responses.len(), 4);
    for r in &c.responses {
        assert!(
            r.skill_ceiling.is_finite() && r.skill_ceiling <= 1.0,
            "{r:?}"
        );
        assert!(r.min_rel_l2 > 0.0 && r.min_rel_l2 < 0.5, "{r:?}");
        if matches!(r.response, Response::Heave | Response::Pitch) {
            assert!(r.skill_ceiling > 0.9, "{r:?}");
        }
    }
    assert!(ceiling(
        &sim,
        3.5,
        8.5,
        1,
        1,
        InitialConditions::Zero,
        &SpectrumOptions::default()
    )
    .is_err());
}

#[test]
fn seakeep_ceiling_prints_the_figures_and_refuses_bad_input() {
    let bin = env!("CARGO_BIN_EXE_seakeep");
    let out = std::process::Command::new(bin)
        .args([
            "ceiling",
            "--hs",
            "3.5",
            "--tz",
            "8.5",
            "--records",
            "3",
            "--threads",
            "1",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["records"], 3);
    let responses = v["responses"].as_array().unwrap();
    assert_eq!(responses.len(), 4);
    for r in responses {
        let skill = r["skill_ceiling"].as_f64().unwrap();
        assert!(skill > 0.5 && skill <= 1.0, "{r}");
    }
    for bad in [
        vec!["--hs=-1", "--tz", "8.5"],
        vec!["--hs", "3.5", "--tz", "8.5", "--records", "1"],
    ] {
        let out = std::process::Command::new(bin)
            .arg("ceiling")
            .args(&bad)
            .output()
            .unwrap();
        assert!(!out.status.success(), "{bad:?} was accepted");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("hs") || err.contains("records"),
            "{bad:?}: {err}"
        );
    }
}

/// `seakeep ceiling --json` with `extra` flags, 2 records on one thread: its JSON.
fn ceiling_json(extra: &[&str]) -> serde_json::Value {
    let base = [
        "ceiling",
        "--hs",
        "3.5",
        "--tz",
        "8.5",
        "--records",
        "2",
        "--threads",
        "1",
    ];
    let out = common::seakeep_ok(&[&base[..], &["--json"], extra].concat());
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The ceiling holds for the model it is measured on: `ceiling` takes `simulate`'s flags for it, and
/// `--mooring` / `--build-up-s` mean what the same fields of `--options` mean.
#[test]
fn seakeep_ceiling_measures_the_model_its_simulator_flags_name() {
    let flags = ceiling_json(&["--mooring", "quasi-static", "--build-up-s", "0"]);
    let options = ceiling_json(&[
        "--options",
        r#"{"mooring": "quasi-static", "build_up_s": 0}"#,
    ]);
    assert_eq!(flags, options);
    let default = ceiling_json(&[]);
    assert_ne!(flags["responses"], default["responses"]);
    let out = common::seakeep(&["ceiling", "--hs", "3.5", "--tz", "8.5", "--mooring", "taut"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--mooring"));
}
