//! `seakeep train --from-model` (the binary): a checkpoint trained by `seakeep train` is fine-tuned on
//! other records with its normaliser kept (the same statistics, to the byte) or refitted (the new
//! data's), from its own weights; the last stdout line names the parent; a parent that does not fit
//! the request fails with the mismatch named and writes nothing.
mod common;

use std::path::Path;
use std::process::Output;

use common::twin::four_response_npz;
use common::{seakeep, seakeep_ok, train_small_heave_fno};
use seakeep::operators::{self, TrainedModel};
use serde_json::Value;

const NT: usize = 64;

/// Runs `seakeep train` and returns its last stdout line, parsed.
fn train(args: &[&str]) -> Value {
    last_line(&seakeep_ok(
        &[&["train", "--threads", "1"][..], args].concat(),
    ))
}

/// The last stdout line of a run, parsed as JSON.
fn last_line(out: &Output) -> Value {
    let stdout = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(stdout.lines().last().expect("a JSON line")).expect("JSON")
}

fn normalizer(m: &TrainedModel) -> Value {
    serde_json::to_value(&m.meta.normalizer).unwrap()
}

/// Largest absolute difference between two models' variables (same names required).
fn weight_distance(a: &TrainedModel, b: &TrainedModel) -> f64 {
    let (va, vb) = (a.var_store().variables(), b.var_store().variables());
    assert_eq!(va.len(), vb.len());
    va.iter()
        .map(|(name, t)| {
            let u = &vb[name];
            (t - u).abs().max().double_value(&[])
        })
        .fold(0.0, f64::max)
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn train_from_model_keeps_or_refits_the_normaliser_and_starts_from_the_parents_weights() {
    let dir = tempfile::tempdir().unwrap();
    let base_data = dir.path().join("base.npz");
    let other_data = dir.path().join("other.npz");
    std::fs::write(&base_data, four_response_npz(20, NT, false, 1)).unwrap();
    // another draw: other records, other normaliser statistics
    std::fs::write(&other_data, four_response_npz(20, NT, false, 9)).unwrap();
    let base = dir.path().join("base");
    let line = last_line(&train_small_heave_fno(
        path(&base_data),
        "2",
        &["--seed", "1"],
        path(&base),
    ));
    assert_eq!(line["from_model"], Value::Null);
    let parent = operators::load_checkpoint(&base).unwrap();

    // One epoch at a negligible learning rate: the weights stay the parent's, so what differs is
    // the normaliser alone.
    for mode in ["keep", "refit"] {
        let out = dir.path().join(mode);
        let line = train(&[
            "--data",
            path(&other_data),
            "--response",
            "heave",
            "--from-model",
            path(&base),
            "--normalizer",
            mode,
            "--preset",
            "small",
            "--epochs",
            "1",
            "--lr",
            "1e-12",
            "--out",
            path(&out),
        ]);
        assert_eq!(line["kind"], "fno");
        assert_eq!(line["from_model"]["checkpoint"], path(&base));
        assert_eq!(line["from_model"]["normalizer"], mode);
        assert!(
            line["test_mse"].as_f64().is_some_and(f64::is_finite),
            "{line}"
        );
        let child = operators::load_checkpoint(&out).unwrap();
        assert_eq!(child.spec(), parent.spec());
        let d = weight_distance(&child, &parent);
        assert!(d < 1e-6, "{mode}: weights moved by {d}");
        if mode == "keep" {
            assert_eq!(normalizer(&child), normalizer(&parent));
        } else {
            assert_ne!(normalizer(&child), normalizer(&parent));
        }
    }

    // A parent that does not fit: named, non-zero exit, nothing written.
    for (args, needle) in [
        (
            vec!["--response", "tension", "--from-model", path(&base)],
            "predicts heave, not tension",
        ),
        (
            vec![
                "--response",
                "heave",
                "--from-model",
                path(&base),
                "--model",
                "gru",
            ],
            "is a fno model",
        ),
        (
            vec!["--response", "heave", "--from-model", "/nonexistent/ckpt"],
            "/nonexistent/ckpt",
        ),
        (
            vec![
                "--response",
                "heave",
                "--model",
                "fno",
                "--normalizer",
                "refit",
            ],
            "--from-model",
        ),
    ] {
        let out_dir = dir.path().join("refused");
        let out = seakeep(
            &[
                &[
                    "train",
                    "--data",
                    path(&other_data),
                    "--epochs",
                    "1",
                    "--out",
                    path(&out_dir),
                ][..],
                &args[..],
            ]
            .concat(),
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
        assert!(!out_dir.exists(), "{args:?} wrote {}", out_dir.display());
    }
}

/// `seakeep predict` (the binary) writes what the library predicts from the same checkpoint: for a
/// multi-response model one `[N, nt]` array per response (each its output block), for a single-response
/// model its one response; the prepared inference form it predicts with changes nothing.
#[test]
fn predict_writes_one_array_per_response_of_the_model() {
    use seakeep::dataset::{Limits, Response};
    use seakeep::operators::{preset, save_checkpoint, Budget, Training};
    use std::sync::atomic::AtomicBool;

    tch::set_num_threads(1);
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("records.npz");
    std::fs::write(&data, four_response_npz(20, NT, false, 3)).unwrap();
    let ds = seakeep::dataset::read_path(&data).unwrap();
    let responses = [Response::Heave, Response::Tension];
    let p = preset("fno", "small", Response::Heave, NT, false).unwrap();
    let mut spec = p.spec.clone();
    spec.io_mut().outputs = responses.len();
    let mut options = p.options.clone();
    options.budget = Budget::Epochs(2);
    options.threads = Some(1);
    let out = Training::new(&ds, &responses, &spec, &options)
        .run(&mut |_| {}, &AtomicBool::new(false))
        .unwrap();
    let ck = dir.path().join("multi");
    save_checkpoint(&out.model, &ck).unwrap();

    let pred = dir.path().join("pred.npz");
    let run = seakeep_ok(&[
        "predict",
        "--model",
        path(&ck),
        "--input",
        path(&data),
        "--out",
        path(&pred),
        "--threads",
        "1",
    ]);
    assert!(
        String::from_utf8_lossy(&run.stderr).contains("predicted heave, tension for 20 records")
    );
    let arrays =
        seakeep::dataset::read_npz_arrays(&std::fs::read(&pred).unwrap(), &Limits::default())
            .unwrap();
    assert_eq!(arrays.keys().collect::<Vec<_>>(), ["heave", "t", "tension"]);
    let own = operators::predict(&out.model, &ds.eta, ds.len(), None).unwrap();
    for (k, r) in responses.iter().enumerate() {
        let a = &arrays[r.name()];
        assert_eq!(a.shape, [20, NT]);
        let seakeep::dataset::ArrayData::F32(got) = &a.data else {
            panic!("{}: not float32", r.name())
        };
        for i in 0..20 {
            let want = &own[(i * 2 + k) * NT..(i * 2 + k + 1) * NT];
            for (g, w) in got[i * NT..(i + 1) * NT].iter().zip(want) {
                assert!(
                    (g - w).abs() <= 1e-4 * (1.0 + w.abs()),
                    "{}: {g} vs {w}",
                    r.name()
                );
            }
        }
    }
}

/// `seakeep study` trains every (kind, response, trial) on a file, in this process, and prints the
/// comparison table the HTTP study answers with: each cell's trials, all succeeded, with finite
/// metrics, and the best kind per response.
#[test]
fn seakeep_study_trains_each_cell_and_prints_the_comparison() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data.npz");
    std::fs::write(&data, four_response_npz(20, NT, false, 1)).unwrap();
    let table = last_line(&seakeep_ok(&[
        "study",
        "--data",
        path(&data),
        "--responses",
        "heave,pitch",
        "--kinds",
        "linear,fno",
        "--preset",
        "small",
        "--epochs",
        "2",
        "--trials",
        "2",
        "--threads",
        "1",
    ]));
    let rows = table["rows"].as_array().expect("rows");
    assert_eq!(rows.len(), 4, "{table}");
    for row in rows {
        assert_eq!(
            (row["trials"].as_u64(), row["succeeded"].as_u64()),
            (Some(2), Some(2)),
            "{row}"
        );
        for metric in ["test_mse", "test_rel_l2", "test_skill", "train_seconds"] {
            assert_eq!(row[metric]["n"], 2, "{metric}: {row}");
            assert!(
                row[metric]["mean"].as_f64().unwrap().is_finite(),
                "{metric}: {row}"
            );
        }
    }
    for response in ["heave", "pitch"] {
        let best = table["best"][response]["kind"].as_str();
        assert!(matches!(best, Some("linear" | "fno")), "{table}");
    }
    let out = seakeep(&["study", "--data", path(&data), "--kinds", "fnord"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("fnord"));
}
