//! Multi-response networks: one FNO, WNO or GRU predicting several responses as output channels, each
//! normalised by its own statistics; the checkpoint round trip keeps them; the kinds without the form
//! and mismatched requests are refused before any training. Also the CPU-time training cap and the
//! per-epoch validation relative L2 the accuracy bench reads its time-to-accuracy from.
use std::sync::atomic::AtomicBool;

use seakeep::dataset::{Dataset, Response};
use seakeep::operators::synthetic::{driven_oscillator, OscillatorConfig};
use seakeep::operators::{
    load_checkpoint, preset, save_checkpoint, train, Budget, ModelSpec, Training,
};

/// The oscillator's heave, plus a "pitch" that is its rate times 1000 (another filter of the same
/// wave, in other units) and a "tension" of 1000 + 50 heave^2 (a nonlinear one, about a pretension).
fn three_responses(records: usize) -> Dataset {
    let mut ds = driven_oscillator(&OscillatorConfig {
        records,
        seed: 11,
        ..Default::default()
    });
    let nt = ds.nt();
    let dt = ds.t[1] - ds.t[0];
    let heave = ds.responses[&Response::Heave].clone();
    let mut pitch = vec![0f32; heave.len()];
    for r in 0..ds.len() {
        let x = &heave[r * nt..(r + 1) * nt];
        for j in 0..nt {
            let (a, b) = (j.saturating_sub(1), (j + 1).min(nt - 1));
            pitch[r * nt + j] = 1000.0 * (x[b] - x[a]) / ((b - a) as f64 * dt) as f32;
        }
    }
    let tension = heave.iter().map(|h| 1000.0 + 50.0 * h * h).collect();
    ds.responses.insert(Response::Pitch, pitch);
    ds.responses.insert(Response::Tension, tension);
    ds
}

fn multi_spec(
    kind: &str,
    outputs: usize,
    nt: usize,
) -> (ModelSpec, seakeep::operators::TrainOptions) {
    let p = preset(kind, "small", Response::Heave, nt, false).unwrap();
    let mut spec = p.spec.clone();
    spec.io_mut().outputs = outputs;
    let mut options = p.options.clone();
    options.seed = 5;
    options.threads = Some(1);
    (spec, options)
}

/// `min_skill`: the bar every response's test skill must clear (the small WNO learns more slowly).
fn learns_several(kind: &str, min_skill: f64) {
    tch::set_num_threads(1);
    let ds = three_responses(160);
    let responses = [Response::Heave, Response::Pitch, Response::Tension];
    let (spec, options) = multi_spec(kind, responses.len(), ds.nt());
    let cancel = AtomicBool::new(false);
    let mut epochs = Vec::new();
    let out = Training::new(&ds, &responses, &spec, &options)
        .run(&mut |p| epochs.push(p.clone()), &cancel)
        .unwrap();
    assert_eq!(out.per_response.len(), 3);
    for (m, r) in out.per_response.iter().zip(responses) {
        assert_eq!(m.response, r);
        println!(
            "MULTI kind={kind} response={} test_rel_l2={:.4} trivial_rel_l2={:.4} skill={:.3}",
            r.name(),
            m.test.rel_l2,
            m.trivial_test.rel_l2,
            m.skill()
        );
        assert!(
            m.skill() > min_skill,
            "{kind} {}: skill {:.3}",
            r.name(),
            m.skill()
        );
    }
    assert_eq!(out.test, out.per_response[0].test);
    assert_eq!(out.model.responses(), responses.to_vec());
    // one mean and std per response, pitch's about 1000 times heave's
    let stats = &out.model.meta.normalizer.response;
    assert_eq!(stats.mean.len(), 3);
    assert!(stats.std[1] > 300.0 * stats.std[0], "{:?}", stats.std);
    assert!(
        (1000.0..1500.0).contains(&stats.mean[2]),
        "{:?}",
        stats.mean
    );
    // every epoch reports the validation relative L2 of each response
    assert!(epochs.iter().all(|p| p.val_rel_l2.len() == 3));
    // the checkpoint round trip predicts the same stacked blocks
    let dir = tempfile::tempdir().unwrap();
    save_checkpoint(&out.model, dir.path()).unwrap();
    let back = load_checkpoint(dir.path()).unwrap();
    assert_eq!(back.responses(), responses.to_vec());
    let n = 4;
    let eta = &ds.eta[..n * ds.nt()];
    let a = seakeep::operators::predict(&out.model, eta, n, None).unwrap();
    let b = seakeep::operators::predict(&back, eta, n, None).unwrap();
    assert_eq!(a.len(), n * 3 * ds.nt());
    assert_eq!(a, b);
}

#[test]
fn fno_learns_three_responses_at_once() {
    learns_several("fno", 0.9);
}

#[test]
fn gru_learns_three_responses_at_once() {
    learns_several("gru", 0.9);
}

#[test]
fn wno_learns_three_responses_at_once() {
    learns_several("wno", 0.3);
}

#[test]
fn a_single_response_spec_is_written_as_before() {
    let (spec, _) = multi_spec("fno", 1, 64);
    let json = serde_json::to_string(&spec).unwrap();
    assert!(!json.contains("outputs"), "{json}");
    let (spec, _) = multi_spec("fno", 2, 64);
    assert!(serde_json::to_string(&spec)
        .unwrap()
        .contains("\"outputs\":2"));
}

#[test]
fn mismatched_multi_response_requests_are_refused_before_training() {
    let ds = three_responses(40);
    let cancel = AtomicBool::new(false);
    // What training `responses` with `spec` and `options` is refused with (no epoch may run).
    let refused =
        |responses: &[Response], spec: &ModelSpec, options: &seakeep::operators::TrainOptions| {
            match Training::new(&ds, responses, spec, options)
                .run(&mut |_| panic!("no epoch may run"), &cancel)
            {
                Err(e) => e.to_string(),
                Ok(_) => panic!("trained"),
            }
        };
    // a kind without the form
    let (spec, options) = multi_spec("deeponet", 2, ds.nt());
    let e = refused(&[Response::Heave, Response::Pitch], &spec, &options);
    assert!(
        e.contains("multi-response") && e.contains("deeponet"),
        "{e}"
    );
    // the spec's output count and the named responses disagree
    let (spec, options) = multi_spec("fno", 2, ds.nt());
    let e = refused(&[Response::Heave], &spec, &options);
    assert!(
        e.contains("2 response(s)") && e.contains("1 were named"),
        "{e}"
    );
    // a response the dataset lacks, named
    let e = refused(&[Response::Heave, Response::Surge], &spec, &options);
    assert!(e.contains("no surge response"), "{e}");
    // the same response twice
    let e = refused(&[Response::Pitch, Response::Pitch], &spec, &options);
    assert!(e.contains("named twice"), "{e}");
}

#[test]
fn the_cpu_time_cap_stops_training_and_is_reported() {
    tch::set_num_threads(1);
    let ds = three_responses(80);
    let (spec, mut options) = multi_spec("fno", 1, ds.nt());
    options.budget = Budget::Epochs(100_000);
    options.max_cpu_seconds = Some(1.5);
    let cancel = AtomicBool::new(false);
    let out = train(&ds, Response::Heave, &spec, &options, &mut |_| {}, &cancel).unwrap();
    let cpu = out.cpu_seconds.expect("CPU time is readable on Linux");
    assert!(out.epochs < 100_000);
    assert!((1.5..30.0).contains(&cpu), "cpu seconds {cpu}");
    let last = out.history.last().unwrap();
    assert!(last.cpu_seconds.unwrap() >= 1.5);
    assert_eq!(last.val_rel_l2.len(), 1);
    // a cap that is not a non-negative number is refused
    options.max_cpu_seconds = Some(-1.0);
    let e = train(&ds, Response::Heave, &spec, &options, &mut |_| {}, &cancel).unwrap_err();
    assert!(e.to_string().contains("max_cpu_seconds"), "{e}");
}
