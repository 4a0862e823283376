//! Checkpoints describe themselves: save, load, predict is bit-identical; mismatches are refused clearly.
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use seakeep::dataset::Response;
use seakeep::operators::synthetic::{driven_oscillator, OscillatorConfig};
use seakeep::operators::{
    load_checkpoint, predict, preset, save_checkpoint, train, Budget, TrainOutcome,
};

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("seakeep-ops-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn quick(kind: &str, ic: bool, nt: usize) -> (TrainOutcome, seakeep::dataset::Dataset) {
    tch::set_num_threads(1);
    let data = driven_oscillator(&OscillatorConfig {
        records: 40,
        nt,
        varying_ic: ic,
        ..Default::default()
    });
    let p = preset(kind, "small", Response::Heave, nt, ic).unwrap();
    let mut o = p.options.clone();
    o.budget = Budget::Epochs(2);
    (
        train(
            &data,
            Response::Heave,
            &p.spec,
            &o,
            &mut |_| {},
            &AtomicBool::new(false),
        )
        .unwrap(),
        data,
    )
}

#[test]
fn save_load_predict_is_bit_identical_for_every_kind() {
    for kind in seakeep::operators::KINDS {
        for ic in [false, true] {
            let (out, data) = quick(kind, ic, 64);
            let dir = tmp(&format!("{kind}-{ic}"));
            save_checkpoint(&out.model, &dir).unwrap();
            let loaded = load_checkpoint(&dir).unwrap();
            assert_eq!(loaded.meta, out.model.meta, "{kind}: metadata round trip");
            let n = 5;
            let eta = &data.eta[..n * 64];
            let icv = ic.then(|| &data.ic[..n * 6]);
            let a = predict(&out.model, eta, n, icv).unwrap();
            let b = predict(&loaded, eta, n, icv).unwrap();
            assert_eq!(a.len(), n * 64);
            assert!(
                a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()),
                "{kind} ic={ic}: predictions differ"
            );
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
}

#[test]
fn weights_of_another_kind_or_shape_are_refused() {
    let (fno, _) = quick("fno", false, 64);
    let (don, _) = quick("deeponet", false, 64);
    let (fno32, _) = quick("fno", false, 32);
    let (a, b, c) = (tmp("refuse-fno"), tmp("refuse-don"), tmp("refuse-fno32"));
    save_checkpoint(&fno.model, &a).unwrap();
    save_checkpoint(&don.model, &b).unwrap();
    save_checkpoint(&fno32.model, &c).unwrap();
    // DeepONet weights under an FNO description.
    std::fs::copy(b.join("weights.safetensors"), a.join("weights.safetensors")).unwrap();
    let e = load_checkpoint(&a)
        .expect_err("mixed checkpoint must be refused")
        .to_string();
    assert!(e.contains("fno") && e.contains("another kind"), "{e}");
    // Same kind, other width: same tensor names, other shapes.
    save_checkpoint(&fno.model, &a).unwrap();
    let meta = std::fs::read_to_string(a.join("model.json"))
        .unwrap()
        .replace("\"width\": 16", "\"width\": 8");
    std::fs::write(a.join("model.json"), meta).unwrap();
    let e = load_checkpoint(&a)
        .expect_err("resized checkpoint must be refused")
        .to_string();
    assert!(
        e.contains("shape") && e.contains("another configuration"),
        "{e}"
    );
    // Inputs of the wrong length are refused with the expected shape.
    let model = load_checkpoint(&c).unwrap();
    let e = predict(&model, &vec![0.0; 2 * 64], 2, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("2 x 32"), "{e}");
    // A varying-IC model needs its initial conditions.
    let (ic_model, data) = quick("fno", true, 32);
    let e = predict(&ic_model.model, &data.eta[..32], 1, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("initial conditions"), "{e}");
    // Unknown format version.
    let meta = std::fs::read_to_string(c.join("model.json"))
        .unwrap()
        .replace("\"format_version\": 1", "\"format_version\": 99");
    std::fs::write(c.join("model.json"), meta).unwrap();
    assert!(load_checkpoint(&c)
        .err()
        .unwrap()
        .to_string()
        .contains("version 99"));
    for d in [a, b, c] {
        std::fs::remove_dir_all(d).unwrap();
    }
}
