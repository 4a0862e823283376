//! Round trips of every format, the fixtures written by real numpy/scipy, determinism and
//! atomic writes.

mod dataset_common;

use dataset_common::{fixture, sample, sorted_by_split, temp_dir};
use seakeep::dataset::mat::{dataset_to_paper_mat, read_mat};
use seakeep::dataset::{
    npz_bytes, read_bytes, read_bytes_with, read_inputs, read_path, read_path_with, to_bytes,
    write_npz, write_npz_with, write_path, write_predictions, Compression, Dataset, DatasetError,
    Format, Limits, ReadOptions, Response,
};

const ALL: [Response; 4] = Response::ALL;

#[test]
fn npz_round_trip_stored_and_deflated() {
    for (k, with_split) in [(0, true), (1, false)] {
        let ds = sample(5, 17, &[Response::Heave, Response::Tension], with_split, k);
        for c in [Compression::Stored, Compression::Deflated] {
            let bytes = npz_bytes(&ds, c).unwrap();
            assert_eq!(read_bytes(&bytes, Format::Npz).unwrap(), ds, "{c:?}");
        }
    }
}

#[test]
fn npz_writer_is_deterministic_with_fixed_timestamps() {
    let ds = sample(3, 10, &ALL, true, 7);
    for c in [Compression::Stored, Compression::Deflated] {
        let a = npz_bytes(&ds, c).unwrap();
        let b = npz_bytes(&ds.clone(), c).unwrap();
        assert_eq!(a, b);
        // First local header: mod time at bytes 10..12, mod date at 12..14 = 1980-01-01 00:00.
        assert_eq!(&a[..4], b"PK\x03\x04");
        assert_eq!(u16::from_le_bytes([a[10], a[11]]), 0);
        assert_eq!(u16::from_le_bytes([a[12], a[13]]), (1 << 5) | 1);
    }
    let stored = npz_bytes(&ds, Compression::Stored).unwrap();
    let deflated = npz_bytes(&ds, Compression::Deflated).unwrap();
    assert_ne!(stored, deflated);
}

#[test]
fn mat_round_trip_seakeep_layout() {
    let ds = sample(4, 9, &ALL, true, 3);
    for compress in [false, true] {
        let bytes = seakeep::dataset::mat::dataset_to_mat(&ds, compress).unwrap();
        assert_eq!(
            read_bytes(&bytes, Format::Mat).unwrap(),
            ds,
            "compress {compress}"
        );
    }
    // A single record stays a single record (MATLAB has no 1-D arrays).
    let one = sample(1, 5, &[Response::Pitch], false, 4);
    let bytes = to_bytes(&one, Format::Mat).unwrap();
    assert_eq!(read_bytes(&bytes, Format::Mat).unwrap(), one);
}

#[test]
fn mat_round_trip_paper_layout() {
    let ds = sorted_by_split(&sample(9, 12, &[Response::Surge, Response::Heave], true, 5));
    for compress in [false, true] {
        let bytes = dataset_to_paper_mat(&ds, Response::Heave, compress).unwrap();
        let back = read_mat(&bytes, Some(Response::Heave), &Limits::default()).unwrap();
        assert_eq!(back.t, ds.t);
        assert_eq!(back.eta, ds.eta);
        assert_eq!(back.split, ds.split);
        assert_eq!(back.responses.len(), 1);
        assert_eq!(
            back.responses[&Response::Heave],
            ds.responses[&Response::Heave]
        );
        assert!(back.ic.iter().all(|&x| x == 0.0));
        assert!(back.seed.iter().all(|&s| s == -1));
    }
    // Without the response name the error says what to do.
    let bytes = dataset_to_paper_mat(&ds, Response::Heave, true).unwrap();
    let err = read_bytes(&bytes, Format::Mat).unwrap_err().to_string();
    assert!(
        err.contains("paper's layout") && err.contains("response"),
        "{err}"
    );
}

#[test]
fn json_and_csv_round_trip_bit_exactly() {
    for (k, resp) in [(0u64, &ALL[..]), (1, &[Response::Tension][..])] {
        let ds = sample(3, 11, resp, k == 0, 20 + k);
        for f in [Format::Json, Format::Csv] {
            let bytes = to_bytes(&ds, f).unwrap();
            assert_eq!(read_bytes(&bytes, f).unwrap(), ds, "{f:?}");
            // Auto-detection finds the format from the bytes alone.
            assert_eq!(Format::detect(&bytes, None).unwrap(), f);
        }
    }
}

#[test]
fn read_path_detects_every_format_and_write_path_is_atomic() {
    let dir = temp_dir("paths");
    let ds = sample(2, 6, &[Response::Heave], true, 9);
    for f in [Format::Npz, Format::Mat, Format::Json, Format::Csv] {
        // A misleading extension: magic bytes win for binary formats and JSON.
        let path = dir.join(format!("data-{}.dat", f.name()));
        write_path(&ds, &path, f).unwrap();
        assert_eq!(read_path(&path).unwrap(), ds, "{f:?}");
    }
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "temp files left: {leftovers:?}");
}

#[test]
fn failed_write_leaves_old_file_and_no_temp() {
    let dir = temp_dir("atomic");
    let path = dir.join("d.npz");
    let good = sample(2, 6, &[Response::Surge], false, 1);
    write_npz(&good, &path).unwrap();
    let before = std::fs::read(&path).unwrap();
    let mut bad = good.clone();
    bad.eta[3] = f32::NAN;
    let err = write_npz_with(&bad, &path, Compression::Deflated).unwrap_err();
    assert!(matches!(err, DatasetError::NonFinite { .. }), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), before);
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    // A directory that does not exist: an Io error naming the path.
    let missing = dir.join("no/such/dir/d.npz");
    let err = write_npz(&good, &missing).unwrap_err();
    assert!(
        matches!(err, DatasetError::Io { .. }) && err.to_string().contains("no/such"),
        "{err}"
    );
}

fn expected() -> serde_json::Value {
    let text = std::fs::read_to_string(fixture("expected.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn flat(v: &serde_json::Value) -> Vec<f64> {
    match v {
        serde_json::Value::Array(a) => a.iter().flat_map(flat).collect(),
        x => vec![x.as_f64().unwrap()],
    }
}

/// Compares a dataset read from a fixture with expected.json (float32 fixtures to f32 rounding).
fn check_fixture(ds: &Dataset, f32_records: bool) {
    let e = expected();
    let close = |name: &str, got: &[f32], want: Vec<f64>| {
        assert_eq!(got.len(), want.len(), "{name}");
        for (k, (g, w)) in got.iter().zip(want).enumerate() {
            // Records are stored as f32 in a Dataset: at most one f32 rounding from the truth.
            let tol = if f32_records {
                0.0
            } else {
                1e-7 * w.abs().max(1e-30)
            };
            assert!(
                (*g as f64 - (w as f32) as f64).abs() <= tol,
                "{name}[{k}]: {g} vs {w}"
            );
        }
    };
    assert_eq!((ds.len(), ds.nt()), (4, 8));
    assert_eq!(ds.t, flat(&e["t"]));
    close("eta", &ds.eta, flat(&e["eta"]));
    close("heave", &ds.responses[&Response::Heave], flat(&e["heave"]));
    close("surge", &ds.responses[&Response::Surge], flat(&e["surge"]));
    close("ic", &ds.ic, flat(&e["ic"]));
    assert_eq!(ds.hs, flat(&e["hs"]));
    assert_eq!(ds.tz, flat(&e["tz"]));
    assert_eq!(ds.seed, vec![10, 11, 12, 13]);
    assert_eq!(ds.split, Some(vec![0, 0, 1, 2]));
    // The IC row 1 is the non-zero one: a transposition would move it.
    assert_eq!(ds.ic[6..12], [0.5, -0.1, 1.5, 0.01, -0.02, 0.03]);
}

#[test]
fn reads_numpy_npz_fixtures() {
    check_fixture(&read_path(fixture("np_f64.npz")).unwrap(), false);
    check_fixture(&read_path(fixture("np_f32_deflate.npz")).unwrap(), true);
    check_fixture(&read_path(fixture("np_fortran_be.npz")).unwrap(), false);
}

#[test]
fn reads_scipy_mat_fixtures() {
    check_fixture(&read_path(fixture("seakeep_deflate.mat")).unwrap(), true);
    let opts = ReadOptions {
        mat_response: Some(Response::Heave),
        ..ReadOptions::default()
    };
    let e = expected();
    for name in ["paper.mat", "paper_deflate.mat"] {
        let ds = read_path_with(fixture(name), &opts).unwrap();
        assert_eq!((ds.len(), ds.nt()), (4, 8), "{name}");
        assert_eq!(ds.t, flat(&e["t"]), "{name}");
        let want: Vec<f32> = flat(&e["eta"]).into_iter().map(|x| x as f32).collect();
        assert_eq!(ds.eta, want, "{name}");
        let want: Vec<f32> = flat(&e["heave"]).into_iter().map(|x| x as f32).collect();
        assert_eq!(ds.responses[&Response::Heave], want, "{name}");
        assert_eq!(ds.split, Some(vec![0, 0, 1, 2]), "{name}");
    }
}

#[test]
fn reads_prediction_inputs_and_writes_predictions() {
    let bytes = std::fs::read(fixture("np_inputs.npz")).unwrap();
    let inp = read_inputs(&bytes, &Limits::default()).unwrap();
    assert_eq!((inp.n, inp.nt), (4, 8));
    assert!(inp.t.is_none());
    let e = expected();
    let want: Vec<f32> = flat(&e["eta"]).into_iter().map(|x| x as f32).collect();
    assert_eq!(inp.eta, want);
    assert_eq!(
        inp.ic.as_ref().unwrap()[6..12],
        [0.5, -0.1, 1.5, 0.01, -0.02, 0.03]
    );

    // JSON input, one record as a flat list.
    let inp = read_inputs(
        br#"{"eta": [0.0, 0.5, 1.0], "t": [0, 0.2, 0.4]}"#,
        &Limits::default(),
    )
    .unwrap();
    assert_eq!(
        (inp.n, inp.nt, inp.t.as_deref()),
        (1, 3, Some(&[0.0, 0.2, 0.4][..]))
    );
    let err = read_inputs(br#"{"eta": [[0.0, 0.5], [1.0]]}"#, &Limits::default()).unwrap_err();
    assert!(err.to_string().contains("row 1"), "{err}");

    // Predictions: t and the response's name.
    let dir = temp_dir("pred");
    let path = dir.join("pred.npz");
    let t: Vec<f64> = (0..4).map(|i| i as f64 * 0.2).collect();
    let pred: Vec<f32> = (0..8).map(|i| i as f32).collect();
    write_predictions(&path, &t, &[(Response::Pitch, &pred)]).unwrap();
    let arrays =
        seakeep::dataset::read_npz_arrays(&std::fs::read(&path).unwrap(), &Limits::default())
            .unwrap();
    assert_eq!(arrays.keys().collect::<Vec<_>>(), ["pitch", "t"]);
    assert_eq!(arrays["pitch"].shape, [2, 4]);
    assert!(write_predictions(&path, &t, &[(Response::Pitch, &pred[..7])]).is_err());
    // a multi-response model's: one array per response
    write_predictions(
        &path,
        &t,
        &[(Response::Heave, &pred), (Response::Tension, &pred[..4])],
    )
    .unwrap();
    let arrays =
        seakeep::dataset::read_npz_arrays(&std::fs::read(&path).unwrap(), &Limits::default())
            .unwrap();
    assert_eq!(arrays.keys().collect::<Vec<_>>(), ["heave", "t", "tension"]);
    assert_eq!(arrays["tension"].shape, [1, 4]);
}

#[test]
fn limits_apply_to_whole_inputs() {
    let ds = sample(3, 50, &[Response::Heave], false, 2);
    let bytes = npz_bytes(&ds, Compression::Stored).unwrap();
    let opts = ReadOptions {
        limits: Limits {
            max_bytes: 1000,
            max_entries: 64,
        },
        ..ReadOptions::default()
    };
    let err = read_bytes_with(&bytes, Format::Npz, &opts).unwrap_err();
    assert!(matches!(err, DatasetError::TooLarge { .. }), "{err}");
}
