//! Case recipes against the paper's tables (sizes and the scatter table's printed totals), and
//! dataset generation: every Dataset field filled, splits, thread-count independence, cancellation.
use seakeep::dataset::{Response, SPLIT_TEST, SPLIT_TRAIN, SPLIT_VALIDATION};
use seakeep::sea::*;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

#[test]
fn scatter_table_matches_the_papers_row_and_column_totals() {
    let cells = north_atlantic_scatter();
    assert_eq!(cells.len(), 73);
    assert_eq!(cells.iter().map(|c| c.count).sum::<usize>(), 1002);
    let rows = [56, 210, 259, 203, 126, 71, 38, 17, 12, 6, 3, 1];
    for (k, total) in rows.iter().enumerate() {
        let hs = 0.5 + k as f64;
        let s: usize = cells.iter().filter(|c| c.hs == hs).map(|c| c.count).sum();
        assert_eq!(s, *total, "row Hs {hs}");
    }
    let cols = [3, 33, 130, 248, 268, 183, 90, 33, 12, 2];
    for (k, total) in cols.iter().enumerate() {
        let tz = 4.5 + k as f64;
        let s: usize = cells.iter().filter(|c| c.tz == tz).map(|c| c.count).sum();
        assert_eq!(s, *total, "column Tz {tz}");
    }
}

#[test]
fn case_recipes_have_the_papers_sizes() {
    let size = |case, r| case_recipe(case, r, 1.0).unwrap().sizes;
    let s = |train, validation, test| CaseSplitSizes {
        train,
        validation,
        test,
    };
    assert_eq!(size(1, Response::Heave), s(800, 100, 100));
    assert_eq!(size(1, Response::Tension), s(2800, 100, 100));
    assert_eq!(size(6, Response::Surge), s(7200, 400, 400));
    assert_eq!(size(2, Response::Pitch), s(14000, 1000, 1000));
    assert_eq!(size(3, Response::Surge), s(959, 23, 20));
    assert_eq!(size(8, Response::Heave), s(959, 23, 20));
    assert_eq!(size(4, Response::Surge), s(14400, 100, 100));
    assert_eq!(size(10, Response::Surge), s(21600, 100, 200));
    let c2 = case_recipe(2, Response::Heave, 1.0).unwrap();
    assert_eq!(c2.train.len(), 7);
    assert_eq!((c2.held_out[0].hs, c2.held_out[0].tz), (3.5, 8.5));
    let c3 = case_recipe(3, Response::Heave, 1.0).unwrap();
    assert_eq!(c3.train.len(), 72);
    assert_eq!(
        (c3.held_out[0].hs, c3.held_out[0].tz, c3.held_out[0].count),
        (2.5, 9.5, 43)
    );
    assert!(c3.train.iter().all(|c| !(c.hs == 2.5 && c.tz == 9.5)));
    assert_eq!(
        case_recipe(7, Response::Heave, 1.0).unwrap().initial,
        InitialConditions::Varying
    );
    let small = case_recipe(3, Response::Heave, 0.05).unwrap();
    assert_eq!(small.sizes.validation, 1);
    assert!(small.train.iter().all(|c| c.count >= 1) && small.sizes.train < 959);
    // A floor on the held-out counts, never above the full case's.
    let floored = seakeep::sea::case_recipe_with(3, Response::Heave, 0.05, 10).unwrap();
    assert_eq!((floored.sizes.validation, floored.sizes.test), (10, 10));
    assert_eq!(floored.held_out[0].count, 20);
    assert_eq!(floored.sizes.train, small.sizes.train);
    let capped = seakeep::sea::case_recipe_with(3, Response::Heave, 0.05, 50).unwrap();
    assert_eq!((capped.sizes.validation, capped.sizes.test), (23, 20));
    assert!(case_recipe(11, Response::Heave, 1.0).is_err());
    assert!(case_recipe(3, Response::Heave, 0.0).is_err());
}

#[test]
fn requests_parse_from_json_and_bad_ones_are_explained() {
    let a: SimulateRequest = serde_json::from_str(
        r#"{"sea_states": [{"hs": 5.5, "tz": 13.5, "count": 2}], "initial": "varying", "seed": 7}"#,
    )
    .unwrap();
    assert_eq!(a.initial, Some(InitialConditions::Varying));
    let b: SimulateRequest = serde_json::from_str(
        r#"{"case": {"case": 3, "response": "surge", "scale": 0.1}, "seed": 1}"#,
    )
    .unwrap();
    assert_eq!(b.case.as_ref().unwrap().case, 3);
    let cancel = AtomicBool::new(false);
    let both = SimulateRequest {
        sea_states: a.sea_states.clone(),
        case: b.case.clone(),
        ..SimulateRequest::default()
    };
    let err = generate(&both, &|_, _| {}, &cancel).unwrap_err();
    assert!(err.to_string().contains("not both"), "{err}");
    let conflict = SimulateRequest {
        initial: Some(InitialConditions::Varying),
        ..b.clone()
    };
    let err = generate(&conflict, &|_, _| {}, &cancel).unwrap_err();
    assert!(err.to_string().contains("initial"), "{err}");
    let bad_hs = SimulateRequest {
        sea_states: vec![SeaStateCount {
            hs: -1.0,
            tz: 8.0,
            count: 1,
        }],
        ..SimulateRequest::default()
    };
    let err = generate(&bad_hs, &|_, _| {}, &cancel).unwrap_err();
    assert!(err.to_string().contains("Hs"), "{err}");
}

#[test]
fn case_dataset_is_complete_split_and_independent_of_thread_count() {
    let req = SimulateRequest {
        case: Some(CaseRequest {
            case: 3,
            response: Response::Heave,
            scale: 0.01,
            min_eval: 0,
        }),
        seed: 99,
        ..SimulateRequest::default()
    };
    let cancel = AtomicBool::new(false);
    let calls = AtomicUsize::new(0);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            generate(
                &req,
                &|done, total| {
                    assert!(done <= total);
                    calls.fetch_add(1, Ordering::Relaxed);
                },
                &cancel,
            )
        })
        .unwrap()
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(
        one, two,
        "same seed must give the same dataset whatever the thread count"
    );
    let recipe = case_recipe(3, Response::Heave, 0.01).unwrap();
    let n = recipe.sizes.train + recipe.sizes.validation + recipe.sizes.test;
    assert_eq!(one.len(), n);
    assert_eq!(calls.load(Ordering::Relaxed), 2 * n);
    assert_eq!(one.nt(), 1000);
    assert!((one.t[1] - 0.2).abs() < 1e-12 && one.t[0] == 0.0);
    assert_eq!(one.eta.len(), n * 1000);
    assert_eq!(one.ic.len(), n * 6);
    assert!(one.ic.iter().all(|v| *v == 0.0));
    for r in Response::ALL {
        let v = &one.responses[&r];
        assert_eq!(v.len(), n * 1000);
        assert!(v.iter().all(|x| x.is_finite()));
    }
    let split = one.split.as_ref().unwrap();
    let count = |s| split.iter().filter(|x| **x == s).count();
    assert_eq!(count(SPLIT_TRAIN), recipe.sizes.train);
    assert_eq!(count(SPLIT_VALIDATION), recipe.sizes.validation);
    assert_eq!(count(SPLIT_TEST), recipe.sizes.test);
    for (i, s) in split.iter().enumerate() {
        let held = one.hs[i] == 2.5 && one.tz[i] == 9.5;
        assert_eq!(held, *s != SPLIT_TRAIN);
    }
    let mut seeds = one.seed.clone();
    seeds.sort();
    seeds.dedup();
    assert_eq!(seeds.len(), n);
    // a record's stored seed regenerates it
    let sim = Simulator::mss_default().unwrap();
    let rec = sim
        .record(
            one.hs[5],
            one.tz[5],
            one.seed[5] as u64,
            InitialConditions::Zero,
            &SpectrumOptions::default(),
        )
        .unwrap();
    let row = one.row(&one.responses[&Response::Heave], 5);
    assert!(rec.heave_m.iter().zip(row).all(|(a, b)| (*a as f32) == *b));
}

#[test]
fn explicit_varying_sea_states_fill_initial_conditions_and_requested_split() {
    let req = SimulateRequest {
        sea_states: vec![SeaStateCount {
            hs: 5.5,
            tz: 13.5,
            count: 4,
        }],
        initial: Some(InitialConditions::Varying),
        seed: 3,
        split: Some(SplitFractions {
            validation: 0.25,
            test: 0.25,
        }),
        ..SimulateRequest::default()
    };
    let ds = generate(&req, &|_, _| {}, &AtomicBool::new(false)).unwrap();
    assert_eq!(
        ds.split,
        Some(vec![SPLIT_TRAIN, SPLIT_TRAIN, SPLIT_VALIDATION, SPLIT_TEST])
    );
    for i in 0..4 {
        let ic = &ds.ic[i * 6..i * 6 + 6];
        assert!(ic.iter().any(|v| *v != 0.0));
        assert_eq!(ic[1], ds.row(&ds.responses[&Response::Heave], i)[0]);
    }
    let none = SimulateRequest { split: None, ..req };
    let cancel = AtomicBool::new(true);
    assert!(matches!(
        generate(&none, &|_, _| {}, &cancel),
        Err(SeaError::Cancelled)
    ));
}
