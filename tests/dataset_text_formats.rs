//! CSV and JSON as users write them by hand, and their error messages.

use seakeep::dataset::{read_bytes, DatasetError, Format, Response};

fn csv(s: &str) -> Result<seakeep::dataset::Dataset, DatasetError> {
    read_bytes(s.as_bytes(), Format::Csv)
}

#[test]
fn csv_from_a_spreadsheet() {
    // Excel in a European locale: BOM, semicolons, quoted header, CRLF, no record column.
    let text =
        "\u{feff}\"Time\";\"ETA\";\"Heave\"\r\n0;0.5;0.01\r\n0.2;0.25;0.02\r\n0.4;-0.5;0.03\r\n";
    let ds = csv(text).unwrap();
    assert_eq!((ds.len(), ds.nt()), (1, 3));
    assert_eq!(ds.eta, vec![0.5, 0.25, -0.5]);
    assert_eq!(ds.responses[&Response::Heave], vec![0.01, 0.02, 0.03]);
    assert_eq!(ds.seed, vec![-1]);
}

#[test]
fn csv_from_pandas_with_index_and_per_record_columns() {
    // df.to_csv() with the index; records out of order; per-record values blank after line 1.
    let text = ",record,t,eta,surge,tension,hs,tz,seed,split,ic_pitch\n\
                0,7,0.0,1,2,3,5.5,13.5,70,2,1.5\n\
                1,7,0.5,4,5,6,,,,,\n\
                2,3,0.0,7,8,9,3.0,9.0,30,0,0\n\
                3,3,0.5,10,11,12,3.0,9.0,30,0,0\n";
    let ds = csv(text).unwrap();
    // Ascending record id: record 3 first.
    assert_eq!(ds.eta, vec![7.0, 10.0, 1.0, 4.0]);
    assert_eq!(ds.responses[&Response::Tension], vec![9.0, 12.0, 3.0, 6.0]);
    assert_eq!(ds.hs, vec![3.0, 5.5]);
    assert_eq!(ds.seed, vec![30, 70]);
    assert_eq!(ds.split, Some(vec![0, 2]));
    assert_eq!(
        ds.ic,
        vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0]
    );
}

/// Reads each case's text in `format`, which must fail with a message holding every one of the case's
/// needles.
fn assert_refused(format: Format, cases: &[(&str, &[&str])]) {
    for (text, needles) in cases {
        let e = read_bytes(text.as_bytes(), format).unwrap_err().to_string();
        for needle in *needles {
            assert!(e.contains(needle), "{text:?}: no `{needle}` in: {e}");
        }
    }
}

#[test]
fn csv_errors_name_line_and_column() {
    assert_refused(
        Format::Csv,
        &[
            (
                "record,t,eta,heave\n0,0,1,x\n",
                &["line 2, column `heave`", "\"x\""],
            ),
            (
                "record,t,eta,heave\n0,0,1,1\n0,0.2,nan,1\n",
                &["`eta`", "line 3", "non-finite"],
            ),
            (
                "record,t,eta,heave\n0,0,1\n",
                &["line 2 has 3 fields, the header has 4"],
            ),
            ("record,t,eta,hieve\n0,0,1,1\n", &["unknown column `hieve`"]),
            ("record,t,eta\n0,0,1\n", &["no response column"]),
            (
                "record,eta,heave\n0,0,1\n",
                &["`t (column `t` or `time`)` is missing"],
            ),
            // Records of different lengths.
            (
                "record,t,eta,heave\n0,0,1,1\n0,0.2,1,1\n1,0,1,1\n",
                &["record 1", "1 time steps", "2 time steps"],
            ),
            // Conflicting per-record values.
            (
                "record,t,eta,heave,hs\n0,0,1,1,5\n0,0.2,1,1,6\n",
                &["line 3, column `hs`", "differs"],
            ),
            // A split column needs a code for every record.
            (
                "record,t,eta,heave,split\n0,0,1,1,\n0,0.2,1,1,\n",
                &["no split code"],
            ),
            ("record,t,eta,heave\n", &["no data lines"]),
            ("", &["no header"]),
        ],
    );
}

#[test]
fn json_errors_are_specific() {
    assert_refused(
        Format::Json,
        &[
            (
                r#"{"t": [0, 0.2], "eta": [[1, 2]], "hieve": [[1, 2]]}"#,
                &["unknown field `hieve`"],
            ),
            (
                r#"{"t": [0, 0.2], "eta": [[1, 2], [3]], "heave": [[1, 2], [3, 4]]}"#,
                &["`eta`", "row 1 with 1 values"],
            ),
            (
                r#"{"t": [0, 0.2], "eta": [[1, null]], "heave": [[1, 2]]}"#,
                &["null", "line 1"],
            ),
            (
                r#"{"t": [0, 0.2], "eta": [[1, 2]], "heave": [[1, 2]], "split": [5]}"#,
                &["split code 5"],
            ),
            (r#"{"t": [0, 0.2], "eta": [[1, 2]]"#, &["malformed json"]),
            (
                r#"{"eta": [[1, 2]], "heave": [[1, 2]]}"#,
                &["missing field `t`"],
            ),
            (
                r#"{"t": [0, 0.2], "eta": [[1, 2]], "heave": [[1, 2]], "ic": [[0, 0, 0]]}"#,
                &["`ic`", "rows of 6 values"],
            ),
        ],
    );
    let ok = read_bytes(
        br#" {"t": [0, 0.2], "eta": [[1, 2]], "pitch": [[1e-3, 2]], "hs": [5.5]}"#,
        Format::Json,
    )
    .unwrap();
    assert_eq!(ok.responses[&Response::Pitch], vec![1e-3, 2.0]);
    assert_eq!(ok.hs, vec![5.5]);
}

#[test]
fn format_detection() {
    use seakeep::dataset::Format as F;
    assert_eq!(F::detect(b"PK\x03\x04rest", None).unwrap(), F::Npz);
    assert_eq!(
        F::detect(b"MATLAB 5.0 MAT-file", Some("csv")).unwrap(),
        F::Mat
    );
    assert_eq!(
        F::detect(b"\xEF\xBB\xBF  {\"t\": 1}", None).unwrap(),
        F::Json
    );
    assert_eq!(F::detect(b"[1, 2]", Some("json")).unwrap(), F::Json);
    assert_eq!(F::detect(b"t,eta\n", None).unwrap(), F::Csv);
    assert_eq!(F::detect(b"t,eta\n", Some("NPZ")).unwrap(), F::Npz);
    let e = F::detect(b"\x93NUMPY\x01\x00", None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("numpy.savez"), "{e}");
    let e = F::detect(b"\x00\xff\xfe\x01binary", None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("unrecognised"), "{e}");
    assert!(F::detect(b"", None).is_err());
    // HDF5 (MATLAB v7.3) is detected as .mat and refused with advice.
    let mut h5 = b"MATLAB 7.3 MAT-file, Platform: GLNXA64".to_vec();
    h5.resize(600, b' ');
    let e = read_bytes(&h5, F::Mat).unwrap_err().to_string();
    assert!(e.contains("v7.3") && e.contains("-v7"), "{e}");
}
