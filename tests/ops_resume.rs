//! Resumable training: a run stopped after epoch k and started again on the same state directory goes
//! on from epoch k + 1, ends with the full epoch count and a model that beats the trivial predictor; a
//! different training on the same directory starts from scratch.
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use seakeep::dataset::Response;
use seakeep::operators::resume::ResumeConfig;
use seakeep::operators::synthetic::{driven_oscillator, OscillatorConfig};
use seakeep::operators::{preset, Budget, OperatorError, Training};

#[test]
fn a_stopped_run_resumes_from_its_last_saved_epoch() {
    tch::set_num_threads(1);
    let ds = driven_oscillator(&OscillatorConfig {
        records: 60,
        nt: 64,
        dt_s: 0.2,
        omega_rad_s: 0.6,
        ..Default::default()
    });
    let p = preset("fno", "small", Response::Heave, 64, false).unwrap();
    let mut options = p.options.clone();
    options.budget = Budget::Epochs(12);
    let dir = tempfile::tempdir().unwrap();
    let resume = ResumeConfig {
        dir: dir.path().join("state"),
        interval: Duration::ZERO,
    };

    let cancel = AtomicBool::new(false);
    let mut seen = Vec::new();
    let first = Training::new(&ds, &[Response::Heave], &p.spec, &options)
        .resuming(&resume)
        .run(
            &mut |e| {
                seen.push(e.epoch);
                if e.epoch == 5 {
                    cancel.store(true, Ordering::SeqCst);
                }
            },
            &cancel,
        );
    assert!(matches!(first, Err(OperatorError::Cancelled)));
    assert_eq!(seen, vec![1, 2, 3, 4, 5]);
    assert!(resume.dir.join("state.json").exists());

    let never = AtomicBool::new(false);
    let mut resumed = Vec::new();
    let outcome = Training::new(&ds, &[Response::Heave], &p.spec, &options)
        .resuming(&resume)
        .run(&mut |e| resumed.push(e.epoch), &never)
        .unwrap();
    assert_eq!(
        resumed,
        (6..=12).collect::<Vec<_>>(),
        "continues after the saved epoch"
    );
    assert_eq!(outcome.epochs, 12);
    assert_eq!(
        outcome.history.len(),
        12,
        "history keeps the epochs of the first attempt"
    );
    assert!(
        outcome.test.rel_l2 < 0.5 * outcome.trivial_test.rel_l2,
        "{:?}",
        outcome.test.rel_l2
    );
    let files: Vec<String> = std::fs::read_dir(&resume.dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.ends_with(".safetensors"))
        .collect();
    assert_eq!(
        files.len(),
        2,
        "only the latest epoch's files are kept: {files:?}"
    );

    // Another seed is another training: the saved state is not used.
    options.seed += 1;
    let mut fresh = Vec::new();
    Training::new(&ds, &[Response::Heave], &p.spec, &options)
        .resuming(&resume)
        .run(&mut |e| fresh.push(e.epoch), &never)
        .unwrap();
    assert_eq!(fresh.first(), Some(&1));
}
