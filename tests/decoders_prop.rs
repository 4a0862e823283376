//! Property tests of every decoder that reads outside bytes: datasets (NPZ and its .npy members, CSV,
//! JSON, MATLAB .mat v5), prediction inputs, and the WAMIT files the simulator loads. Random bytes,
//! truncations and bit flips of valid files never panic, and every refusal is an error with a message.
//! `SEAKEEP_PROP_CASES` sets the cases per property (64 by default; `make soak` raises it).

use proptest::prelude::*;
use seakeep::dataset::mat::read_mat_arrays;
use seakeep::dataset::npy::read_npy;
use seakeep::dataset::{
    read_bytes_with, read_inputs, read_npz_arrays, to_bytes, Dataset, Format, Limits, ReadOptions,
    Response,
};
use seakeep::sea::{HydroDatabase, WamitTexts, WamitUnits};

fn cases() -> u32 {
    std::env::var("SEAKEEP_PROP_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(64)
}

fn options() -> ReadOptions {
    ReadOptions {
        limits: Limits {
            max_bytes: 1 << 20,
            max_entries: 64,
        },
        mat_response: Some(Response::Heave),
    }
}

/// Every dataset decoder on `bytes`: the number that accepted them. Each refusal must say why.
fn decode_all(bytes: &[u8]) -> Result<usize, TestCaseError> {
    let opts = options();
    let mut results: Vec<(String, Result<(), String>)> = Vec::new();
    for f in [Format::Npz, Format::Csv, Format::Json, Format::Mat] {
        let r = read_bytes_with(bytes, f, &opts);
        results.push((f.name().into(), r.map(|_| ()).map_err(|e| e.to_string())));
    }
    let r = read_inputs(bytes, &opts.limits);
    results.push(("inputs".into(), r.map(|_| ()).map_err(|e| e.to_string())));
    let r = read_npy(bytes, opts.limits.max_bytes);
    results.push(("npy".into(), r.map(|_| ()).map_err(|e| e.to_string())));
    let r = read_npz_arrays(bytes, &opts.limits);
    results.push((
        "npz arrays".into(),
        r.map(|_| ()).map_err(|e| e.to_string()),
    ));
    let r = read_mat_arrays(bytes, &opts.limits);
    results.push((
        "mat arrays".into(),
        r.map(|_| ()).map_err(|e| e.to_string()),
    ));
    if let Err(e) = Format::detect(bytes, None) {
        prop_assert!(!e.to_string().trim().is_empty());
    }
    let mut ok = 0;
    for (what, r) in results {
        match r {
            Ok(()) => ok += 1,
            Err(m) => prop_assert!(
                !m.trim().is_empty(),
                "{} refused with an empty message",
                what
            ),
        }
    }
    Ok(ok)
}

fn sample() -> Dataset {
    let (n, nt) = (3, 16);
    let wave = |k: usize| -> Vec<f32> {
        (0..n * nt)
            .map(|i| ((i * (k + 3)) % 17) as f32 * 0.1 - 0.8)
            .collect()
    };
    Dataset {
        t: (0..nt).map(|i| i as f64 * 0.2).collect(),
        eta: wave(0),
        responses: [(Response::Heave, wave(1)), (Response::Pitch, wave(2))]
            .into_iter()
            .collect(),
        ic: (0..n * 6).map(|i| i as f32 * 0.01).collect(),
        hs: vec![5.5, 3.5, 2.5],
        tz: vec![13.5, 9.5, 7.5],
        seed: vec![1, 2, 3],
        split: Some(vec![0, 1, 2]),
    }
}

/// Valid files of every format: written by seakeep, and numpy / scipy fixtures.
fn valid_files() -> Vec<(String, Format, Vec<u8>)> {
    let ds = sample();
    let mut v: Vec<(String, Format, Vec<u8>)> =
        [Format::Npz, Format::Csv, Format::Json, Format::Mat]
            .into_iter()
            .map(|f| {
                (
                    format!("seakeep.{}", f.name()),
                    f,
                    to_bytes(&ds, f).unwrap(),
                )
            })
            .collect();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/dataset");
    for name in [
        "np_f64.npz",
        "np_fortran_be.npz",
        "paper.mat",
        "paper_deflate.mat",
    ] {
        let f = if name.ends_with(".npz") {
            Format::Npz
        } else {
            Format::Mat
        };
        v.push((
            name.into(),
            f,
            std::fs::read(format!("{dir}/{name}")).unwrap(),
        ));
    }
    v
}

const MAGIC: [&[u8]; 7] = [
    b"",
    b"PK\x03\x04",
    b"\x93NUMPY\x01\x00",
    b"\x93NUMPY\x03\x00",
    b"MATLAB 5.0 MAT-file",
    b"{\"t\": [0, 0.2], \"eta\": [[",
    b"record,t,eta,heave\n0,0,",
];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn random_bytes_are_refused_with_a_message(
        magic in 0..MAGIC.len(),
        tail in proptest::collection::vec(any::<u8>(), 0..2048),
    ) {
        let mut bytes = MAGIC[magic].to_vec();
        bytes.extend(tail);
        prop_assert_eq!(decode_all(&bytes)?, 0, "random bytes were accepted");
    }

    #[test]
    fn truncated_files_never_panic_and_binary_ones_fail(file in 0..8usize, cut in any::<prop::sample::Index>()) {
        let files = valid_files();
        let (name, format, bytes) = &files[file % files.len()];
        let cut = cut.index(bytes.len());
        let part = &bytes[..cut];
        decode_all(part)?;
        // A zip archive ends with its directory: any cut loses it.
        if *format == Format::Npz {
            let r = read_bytes_with(part, Format::Npz, &options());
            prop_assert!(r.is_err(), "{} cut at {} of {} was accepted", name, cut, bytes.len());
        }
    }

    #[test]
    fn flipped_bits_never_panic(
        file in 0..8usize,
        flips in proptest::collection::vec((any::<prop::sample::Index>(), 0..8u8), 1..6),
    ) {
        let files = valid_files();
        let (_, format, bytes) = &files[file % files.len()];
        let mut b = bytes.clone();
        for (at, bit) in flips {
            let i = at.index(b.len());
            b[i] ^= 1 << bit;
        }
        decode_all(&b)?;
        if let Err(e) = read_bytes_with(&b, *format, &options()) {
            prop_assert!(!e.to_string().trim().is_empty());
        }
    }

    #[test]
    fn spliced_files_never_panic(a in 0..8usize, b in 0..8usize, at in any::<prop::sample::Index>(), from in any::<prop::sample::Index>()) {
        // The head of one valid file on the tail of another: well-formed headers over foreign bodies.
        let files = valid_files();
        let (x, y) = (&files[a % files.len()].2, &files[b % files.len()].2);
        let mut spliced = x[..at.index(x.len())].to_vec();
        spliced.extend_from_slice(&y[from.index(y.len())..]);
        decode_all(&spliced)?;
    }
}

/// The shipped platform's WAMIT files (.1 radiation, .3 excitation, .4 RAOs, .hst hydrostatics, .9 drift,
/// .frc forces), each read by its own parser when the database is built.
fn wamit_files() -> Vec<(&'static str, String)> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/data/platforms/mss-semisub");
    ["1", "3", "4", "hst", "9", "frc"]
        .into_iter()
        .map(|ext| {
            let text = std::fs::read_to_string(format!("{dir}/semisub.{ext}")).unwrap();
            (ext, text)
        })
        .collect()
}

fn database(texts: &[String]) -> Result<HydroDatabase, seakeep::sea::SeaError> {
    let t = WamitTexts {
        stem: "damaged/semisub",
        radiation_1: &texts[0],
        excitation_3: &texts[1],
        rao_4: Some(&texts[2]),
        hydrostatics_hst: &texts[3],
        drift_9: Some(&texts[4]),
        forces_frc: &texts[5],
    };
    HydroDatabase::from_texts(&t, WamitUnits::default())
}

fn mutate_text(text: &str, op: u8, at: usize, junk: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let i = at % lines.len().max(1);
    match op % 5 {
        // Truncated at a character boundary.
        0 => text.chars().take(at % (text.chars().count() + 1)).collect(),
        // A line removed.
        1 => lines
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != i)
            .map(|(_, l)| *l)
            .collect::<Vec<_>>()
            .join("\n"),
        // A line replaced by junk.
        2 => lines
            .iter()
            .enumerate()
            .map(|(k, l)| if k == i { junk } else { l })
            .collect::<Vec<_>>()
            .join("\n"),
        // One field of a line replaced by junk (a number that is not one, NaN, a huge index).
        3 => lines
            .iter()
            .enumerate()
            .map(|(k, l)| {
                if k != i {
                    return l.to_string();
                }
                let mut fields: Vec<String> = l.split_whitespace().map(String::from).collect();
                if !fields.is_empty() {
                    let j = at % fields.len();
                    fields[j] = junk.to_string();
                }
                fields.join(" ")
            })
            .collect::<Vec<_>>()
            .join("\n"),
        // Junk alone.
        _ => junk.to_string(),
    }
}

proptest! {
    // Building the database computes retardation kernels: fewer, costlier cases.
    #![proptest_config(ProptestConfig::with_cases((cases() / 2).max(8)))]

    #[test]
    fn a_damaged_wamit_file_is_an_error_not_a_panic(
        file in 0..6usize,
        op in any::<u8>(),
        at in any::<usize>(),
        junk in prop_oneof![
            Just("NaN".to_string()), Just("inf".to_string()), Just("-1".to_string()),
            Just("99999999999999999999".to_string()), Just("7".to_string()), Just(String::new()),
            ".{0,40}",
        ],
    ) {
        let mut texts: Vec<String> = wamit_files().into_iter().map(|(_, t)| t).collect();
        texts[file] = mutate_text(&texts[file], op, at, &junk);
        if let Err(e) = database(&texts) {
            prop_assert!(!e.to_string().trim().is_empty());
        }
    }

    #[test]
    fn random_text_as_a_wamit_file_is_refused(file in 0..6usize, junk in proptest::collection::vec(any::<u8>(), 0..512)) {
        let mut texts: Vec<String> = wamit_files().into_iter().map(|(_, t)| t).collect();
        texts[file] = String::from_utf8_lossy(&junk).into_owned();
        // The .4 RAOs are only compared against, never needed: junk there may still build. An empty .9
        // reads as "no drift coefficients" (the file is optional), not as junk.
        let text = &texts[file];
        let blank = text.trim().is_empty();
        match database(&texts) {
            Err(e) => prop_assert!(!e.to_string().trim().is_empty()),
            Ok(_) => prop_assert!(
                file == 2 || (file == 4 && blank),
                "junk as semisub.{} was accepted",
                wamit_files()[file].0
            ),
        }
    }
}

#[test]
fn the_valid_files_decode() {
    // The properties above start from files that are valid: check they are.
    for (name, format, bytes) in valid_files() {
        read_bytes_with(&bytes, format, &options()).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    let texts: Vec<String> = wamit_files().into_iter().map(|(_, t)| t).collect();
    database(&texts).expect("the shipped platform builds");
}
