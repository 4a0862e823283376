//! Validation rules and defaults, splits and summaries.

mod dataset_common;

use std::collections::BTreeMap;

use dataset_common::sample;
use seakeep::dataset::arrays::{dataset_from_arrays, dataset_to_arrays, Arrays};
use seakeep::dataset::summary::sha256_hex;
use seakeep::dataset::{
    assign_splits, check_time_grid, npz_bytes, read_bytes, summarize, validate, write_npz_arrays,
    ArrayData, Compression, DatasetError, Format, NdArray, Response, SplitFractions, DEFAULT_SEED,
};

fn arrays(ds: &seakeep::dataset::Dataset) -> Arrays {
    dataset_to_arrays(ds).into_iter().collect()
}

fn msg(e: DatasetError) -> String {
    e.to_string()
}

#[test]
fn defaults_for_absent_optional_arrays() {
    let ds = sample(3, 8, &[Response::Heave], false, 1);
    let mut a = arrays(&ds);
    for k in ["ic", "hs", "tz", "seed"] {
        a.remove(k);
    }
    // An unknown extra array is ignored.
    a.insert(
        "comment".into(),
        NdArray::f64(vec![2], vec![1.0, 2.0]).unwrap(),
    );
    let back = dataset_from_arrays(a).unwrap();
    assert!(back.ic.iter().all(|&x| x == 0.0) && back.ic.len() == 18);
    assert_eq!(back.hs, vec![0.0; 3]);
    assert_eq!(back.tz, vec![0.0; 3]);
    assert_eq!(back.seed, vec![DEFAULT_SEED; 3]);
    assert_eq!(back.split, None);
    assert_eq!(back.eta, ds.eta);
}

#[test]
fn missing_and_misshapen_arrays_are_named() {
    let ds = sample(3, 8, &[Response::Heave], true, 2);
    // Each case: one array removed (None) or replaced, and what the message must say.
    let cases: Vec<(&str, Option<NdArray>, &[&str])> = vec![
        ("t", None, &["`t` is missing", "eta (3, 8)"]),
        ("heave", None, &["no response array"]),
        (
            "heave",
            Some(NdArray::f32(vec![3, 7], vec![0.0; 21]).unwrap()),
            &["`heave` has shape (3, 7), expected (3, 8)"],
        ),
        (
            "ic",
            Some(NdArray::f32(vec![3, 5], vec![0.0; 15]).unwrap()),
            &["`ic` has shape (3, 5), expected (3, 6)"],
        ),
        (
            "hs",
            Some(NdArray::f64(vec![2], vec![1.0; 2]).unwrap()),
            &["`hs` has shape (2,), expected (3,)"],
        ),
        (
            "eta",
            Some(NdArray::f32(vec![3, 9], vec![0.0; 27]).unwrap()),
            &["`eta` has shape (3, 9)"],
        ),
        (
            "eta",
            Some(NdArray::new(vec![3, 8], ArrayData::Bool(vec![true; 24])).unwrap()),
            &["`eta` has dtype bool"],
        ),
    ];
    for (name, replacement, needles) in cases {
        let mut a = arrays(&ds);
        match replacement {
            Some(x) => {
                a.insert(name.into(), x);
            }
            None => {
                a.remove(name);
            }
        }
        let e = msg(dataset_from_arrays(a).unwrap_err());
        for needle in needles {
            assert!(e.contains(needle), "{name}: no `{needle}` in: {e}");
        }
    }
}

#[test]
fn non_finite_values_are_located() {
    let mut ds = sample(3, 8, &[Response::Heave, Response::Pitch], false, 3);
    ds.responses.get_mut(&Response::Pitch).unwrap()[2 * 8 + 5] = f32::INFINITY;
    let e = msg(validate(&ds).unwrap_err());
    assert!(
        e.contains("`pitch`") && e.contains("row 2, column 5") && e.contains("inf"),
        "{e}"
    );
    // The same through a file: the NPZ reader refuses it with the same location.
    let mut a = arrays(&sample(3, 8, &[Response::Heave], false, 3));
    let mut eta = vec![0.0f64; 24];
    eta[9] = f64::NAN;
    a.insert("eta".into(), NdArray::f64(vec![3, 8], eta).unwrap());
    let named: Vec<(String, NdArray)> = a.into_iter().collect();
    let refs: Vec<(&str, &NdArray)> = named.iter().map(|(n, x)| (n.as_str(), x)).collect();
    let bytes = write_npz_arrays(&refs, Compression::Stored).unwrap();
    let e = msg(read_bytes(&bytes, Format::Npz).unwrap_err());
    assert!(
        e.contains("`eta`") && e.contains("row 1, column 1") && e.contains("NaN"),
        "{e}"
    );

    let mut ds = sample(2, 8, &[Response::Heave], false, 3);
    ds.hs[1] = f64::NAN;
    assert!(
        msg(validate(&ds).unwrap_err()).contains("`hs` holds a non-finite value (NaN) at index 1")
    );
}

#[test]
fn time_grid_rules() {
    let dt = 0.2;
    let good: Vec<f64> = (0..100).map(|i| i as f64 * dt).collect();
    assert!((check_time_grid(&good).unwrap() - dt).abs() < 1e-12);
    // float32-stored grids are within tolerance.
    let f32grid: Vec<f64> = good.iter().map(|&x| x as f32 as f64).collect();
    assert!(check_time_grid(&f32grid).is_ok());
    // Starting at dt (MATLAB's 0.2:0.2:20) is refused.
    let shifted: Vec<f64> = good.iter().map(|x| x + dt).collect();
    assert!(msg(check_time_grid(&shifted).unwrap_err()).contains("must start at 0"));
    // One skipped sample.
    let mut skipped = good.clone();
    skipped.remove(50);
    skipped.push(100.0 * dt);
    let e = msg(check_time_grid(&skipped).unwrap_err());
    assert!(e.contains("not uniform") && e.contains("t[1]"), "{e}");
    // Jitter of 0.2 % of dt on one sample.
    let mut jitter = good.clone();
    jitter[40] += 0.002 * dt;
    assert!(msg(check_time_grid(&jitter).unwrap_err()).contains("t[40]"));
    assert!(check_time_grid(&[0.0]).is_err());
    assert!(msg(check_time_grid(&[0.0, 0.0, 0.0]).unwrap_err()).contains("not increasing"));
    assert!(msg(check_time_grid(&[0.0, f64::NAN]).unwrap_err()).contains("non-finite"));
}

#[test]
fn split_codes_and_counts() {
    let ds = sample(3, 8, &[Response::Heave], true, 4);
    let mut a = arrays(&ds);
    a.insert(
        "split".into(),
        NdArray::new(vec![3], ArrayData::I64(vec![0, 3, 1])).unwrap(),
    );
    let e = msg(dataset_from_arrays(a).unwrap_err());
    assert!(
        e.contains("`split`") && e.contains("index 1") && e.contains("code 3"),
        "{e}"
    );
    // MATLAB-style float codes are accepted when integral.
    let mut a = arrays(&ds);
    a.insert(
        "split".into(),
        NdArray::f64(vec![3], vec![0.0, 2.0, 1.0]).unwrap(),
    );
    assert_eq!(dataset_from_arrays(a).unwrap().split, Some(vec![0, 2, 1]));
    let mut a = arrays(&ds);
    a.insert(
        "seed".into(),
        NdArray::f64(vec![3], vec![1.0, 2.5, 3.0]).unwrap(),
    );
    assert!(msg(dataset_from_arrays(a).unwrap_err()).contains("2.5 is not an integer"));
}

#[test]
fn n_zero_and_nt_one_are_refused() {
    let ds = sample(1, 8, &[Response::Heave], false, 5);
    let mut a = arrays(&ds);
    a.insert("eta".into(), NdArray::f32(vec![0, 8], vec![]).unwrap());
    a.insert("heave".into(), NdArray::f32(vec![0, 8], vec![]).unwrap());
    assert!(msg(dataset_from_arrays(a).unwrap_err()).contains("N = 0"));
    let mut a = Arrays::new();
    a.insert("t".into(), NdArray::f64(vec![1], vec![0.0]).unwrap());
    a.insert("eta".into(), NdArray::f32(vec![1, 1], vec![0.0]).unwrap());
    a.insert("heave".into(), NdArray::f32(vec![1, 1], vec![0.0]).unwrap());
    assert!(msg(dataset_from_arrays(a).unwrap_err()).contains("at least 2 time steps"));
}

#[test]
fn seeded_split_is_deterministic_and_sized() {
    let f = SplitFractions::default();
    let a = assign_splits(1000, f, 42).unwrap();
    assert_eq!(a, assign_splits(1000, f, 42).unwrap());
    assert_ne!(a, assign_splits(1000, f, 43).unwrap());
    let count = |c| a.iter().filter(|&&x| x == c).count();
    assert_eq!((count(0), count(1), count(2)), (800, 100, 100));
    // Pinned: a change of the shuffle (rand upgrade) would silently re-split stored datasets.
    assert_eq!(assign_splits(10, f, 0).unwrap(), pinned_split());
    let paper = SplitFractions {
        validation: 100.0 / 14600.0,
        test: 100.0 / 14600.0,
    };
    let p = assign_splits(14600, paper, 1).unwrap();
    assert_eq!(p.iter().filter(|&&x| x == 2).count(), 100);
    assert!(assign_splits(
        10,
        SplitFractions {
            validation: 0.7,
            test: 0.5
        },
        0
    )
    .is_err());
    assert!(assign_splits(
        10,
        SplitFractions {
            validation: -0.1,
            test: 0.5
        },
        0
    )
    .is_err());
}

fn pinned_split() -> Vec<u8> {
    vec![0, 0, 0, 1, 0, 0, 0, 0, 2, 0]
}

#[test]
fn summary_reports_what_the_server_records() {
    let mut ds = sample(5, 11, &[Response::Tension, Response::Surge], true, 8);
    ds.split = Some(vec![0, 0, 1, 2, 0]);
    let bytes = npz_bytes(&ds, Compression::Stored).unwrap();
    let s = summarize(&ds, &bytes);
    assert_eq!((s.n, s.nt), (5, 11));
    assert!((s.dt - 0.2).abs() < 1e-12 && (s.duration_s - 2.0).abs() < 1e-12);
    assert_eq!(s.responses, vec![Response::Surge, Response::Tension]);
    assert!(s.nonzero_ic);
    let states: Vec<(f64, f64, usize)> =
        s.sea_states.iter().map(|x| (x.hs, x.tz, x.count)).collect();
    assert_eq!(states, vec![(3.25, 9.125, 2), (5.5, 13.5, 3)]);
    let sc = s.split_counts.unwrap();
    assert_eq!((sc.train, sc.validation, sc.test), (3, 1, 1));
    assert_eq!(s.sha256, sha256_hex(&bytes));
    assert_eq!(s.file_bytes, bytes.len() as u64);
    // Known-answer test of the hash.
    assert_eq!(
        sha256_hex(b"abc"),
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    );
    ds.ic.iter_mut().for_each(|x| *x = 0.0);
    assert!(!summarize(&ds, &bytes).nonzero_ic);
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(json["responses"], serde_json::json!(["surge", "tension"]));
    let _: BTreeMap<String, serde_json::Value> = serde_json::from_value(json).unwrap();
}
