//! Hostile input: random bytes, truncated and bit-flipped valid files, absurd size claims and
//! decompression bombs must give an error, never a panic or a huge allocation.

mod dataset_common;

use dataset_common::{fixture, sample};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use seakeep::dataset::mat::{read_mat_arrays, write_mat};
use seakeep::dataset::npy::read_npy;
use seakeep::dataset::{
    read_bytes_with, read_inputs, read_npz_arrays, to_bytes, write_npz_arrays, ArrayData,
    Compression, DatasetError, Format, Limits, NdArray, ReadOptions, Response,
};

const FORMATS: [Format; 4] = [Format::Npz, Format::Mat, Format::Json, Format::Csv];

fn small_limits() -> Limits {
    Limits {
        max_bytes: 1 << 20,
        max_entries: 64,
    }
}

/// Every reader on `bytes`; any result but a panic is fine. Returns how many succeeded.
fn all_readers(bytes: &[u8]) -> usize {
    let opts = ReadOptions {
        limits: small_limits(),
        mat_response: Some(Response::Heave),
    };
    let mut ok = 0;
    for f in FORMATS {
        ok += read_bytes_with(bytes, f, &opts).is_ok() as usize;
    }
    ok += read_inputs(bytes, &opts.limits).is_ok() as usize;
    ok += read_npy(bytes, 1 << 20).is_ok() as usize;
    ok += read_npz_arrays(bytes, &opts.limits).is_ok() as usize;
    ok += read_mat_arrays(bytes, &opts.limits).is_ok() as usize;
    let _ = Format::detect(bytes, None);
    ok
}

#[test]
fn random_bytes_never_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let prefixes: [&[u8]; 6] = [
        b"",
        b"PK\x03\x04",
        b"\x93NUMPY\x01\x00",
        b"\x93NUMPY\x02\x00",
        b"{\"t\": [",
        b"record,t,eta,heave\n",
    ];
    for k in 0..3000 {
        let len = rng.gen_range(0..600);
        let mut b: Vec<u8> = prefixes[k % prefixes.len()].to_vec();
        b.extend((0..len).map(|_| rng.gen::<u8>()));
        assert_eq!(all_readers(&b), 0, "random input {k} was accepted");
    }
    // A valid .mat header followed by random elements.
    let mut header = write_mat(&[], false).unwrap();
    assert_eq!(header.len(), 128);
    for k in 0..2000 {
        header.truncate(128);
        let len = rng.gen_range(0..300);
        header.extend((0..len).map(|_| rng.gen::<u8>()));
        if k % 3 == 0 && len >= 8 {
            // A plausible miMATRIX tag so parsing goes deeper.
            header[128..136].copy_from_slice(&[14, 0, 0, 0, len as u8, 0, 0, 0]);
        }
        let _ = all_readers(&header);
    }
}

fn valid_files() -> Vec<(String, Vec<u8>)> {
    let mut v = Vec::new();
    for name in [
        "np_f64.npz",
        "np_f32_deflate.npz",
        "np_fortran_be.npz",
        "np_inputs.npz",
        "paper.mat",
        "paper_deflate.mat",
        "seakeep_deflate.mat",
    ] {
        v.push((name.to_string(), std::fs::read(fixture(name)).unwrap()));
    }
    let ds = sample(2, 5, &[Response::Heave, Response::Surge], true, 3);
    for f in FORMATS {
        v.push((format!("generated.{}", f.name()), to_bytes(&ds, f).unwrap()));
    }
    v.push((
        "uncompressed.mat".into(),
        seakeep::dataset::mat::dataset_to_mat(&ds, false).unwrap(),
    ));
    v
}

#[test]
fn truncated_files_never_panic_and_fail() {
    for (name, bytes) in valid_files() {
        assert!(all_readers(&bytes) > 0, "{name} should be readable");
        for cut in 0..bytes.len() {
            let part = &bytes[..cut];
            let opts = ReadOptions {
                limits: small_limits(),
                mat_response: Some(Response::Heave),
            };
            let f = Format::detect(&bytes, Some(name.rsplit('.').next().unwrap_or(""))).unwrap();
            // The CSV writer's output cut at a line end is still a valid (shorter) CSV, and JSON
            // cut nowhere is; binary formats must always fail.
            let r = read_bytes_with(part, f, &opts);
            // A .mat file has no end marker: cut exactly between two variables it is a valid
            // file with fewer variables. Anywhere else it must fail.
            let mat_boundary = f == Format::Mat && mat_element_ends(&bytes).contains(&cut);
            if matches!(f, Format::Npz | Format::Mat | Format::Json) && !mat_boundary {
                if let Ok(ds) = r {
                    panic!(
                        "{name} cut at {cut} of {} was accepted: {ds:?}",
                        bytes.len()
                    );
                }
            }
            let _ = all_readers(part);
        }
    }
}

/// Byte offsets where the top-level elements of a little-endian .mat file end.
fn mat_element_ends(b: &[u8]) -> Vec<usize> {
    let mut ends = Vec::new();
    let mut pos = 128;
    while pos + 8 <= b.len() {
        let ty = u32::from_le_bytes([b[pos], b[pos + 1], b[pos + 2], b[pos + 3]]);
        let n = u32::from_le_bytes([b[pos + 4], b[pos + 5], b[pos + 6], b[pos + 7]]) as usize;
        pos += 8 + n;
        if ty != 15 {
            pos = pos.div_ceil(8) * 8;
        }
        ends.push(pos);
    }
    ends
}

#[test]
fn bit_flips_never_panic() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    for (_, bytes) in valid_files() {
        for _ in 0..400 {
            let mut b = bytes.clone();
            for _ in 0..rng.gen_range(1..4) {
                let i = rng.gen_range(0..b.len());
                b[i] ^= 1 << rng.gen_range(0..8);
            }
            let _ = all_readers(&b);
        }
    }
}

fn too_large(e: DatasetError) -> bool {
    matches!(e, DatasetError::TooLarge { .. })
}

#[test]
fn absurd_npy_claims_are_refused_before_allocating() {
    // An npz member whose header claims 10^12 float64 values but holds none.
    let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000, 1000000), }";
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    npy.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    npy.extend_from_slice(dict.as_bytes());
    let e = read_npy(&npy, Limits::default().max_bytes).unwrap_err();
    assert!(too_large(e));
    // Within the limit but not in the file: truncated, not allocated.
    let dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (1000, 1000), }";
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    npy.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    npy.extend_from_slice(dict.as_bytes());
    let e = read_npy(&npy, 1 << 30).unwrap_err().to_string();
    assert!(
        e.contains("truncated data") && e.contains("4000000 bytes"),
        "{e}"
    );
    // Overflowing shapes.
    let dict = "{'descr': '<f8', 'fortran_order': False, 'shape': (18446744073709551615, 3), }";
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    npy.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    npy.extend_from_slice(dict.as_bytes());
    assert!(read_npy(&npy, u64::MAX).is_err());
    // Unsupported dtypes are named.
    let dict = "{'descr': '<c16', 'fortran_order': False, 'shape': (3,), }";
    let mut npy = b"\x93NUMPY\x01\x00".to_vec();
    npy.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    npy.extend_from_slice(dict.as_bytes());
    let e = read_npy(&npy, 1 << 20).unwrap_err().to_string();
    assert!(e.contains("c16"), "{e}");
}

#[test]
fn zip_and_zlib_bombs_stop_at_the_limit() {
    // 40 MB of zeros deflates to ~40 KB; with a 1 MiB limit reading must stop early.
    let zeros = NdArray::new(vec![10_000_000], ArrayData::F32(vec![0.0; 10_000_000])).unwrap();
    let bomb = write_npz_arrays(&[("eta", &zeros)], Compression::Deflated).unwrap();
    assert!(bomb.len() < 200_000, "{}", bomb.len());
    assert!(too_large(
        read_npz_arrays(&bomb, &small_limits()).unwrap_err()
    ));
    let bomb = write_mat(&[("eta", &zeros)], true).unwrap();
    assert!(bomb.len() < 200_000, "{}", bomb.len());
    assert!(too_large(
        read_mat_arrays(&bomb, &small_limits()).unwrap_err()
    ));
    // Many members.
    let one = NdArray::f64(vec![1], vec![1.0]).unwrap();
    let names: Vec<String> = (0..100).map(|i| format!("a{i}")).collect();
    let members: Vec<(&str, &NdArray)> = names.iter().map(|n| (n.as_str(), &one)).collect();
    let many = write_npz_arrays(&members, Compression::Stored).unwrap();
    assert!(too_large(
        read_npz_arrays(&many, &small_limits()).unwrap_err()
    ));
}

#[test]
fn absurd_mat_dimensions_are_refused() {
    // A miMATRIX declaring 10^6 x 10^6 doubles with 8 bytes of data.
    let tiny = NdArray::f64(vec![1, 1], vec![1.0]).unwrap();
    let mut b = write_mat(&[("eta", &tiny)], false).unwrap();
    // Dimensions subelement: matrix tag (8) + flags (16) + dims tag (8) → dims at 128+32.
    let at = 128 + 32;
    b[at..at + 4].copy_from_slice(&1_000_000i32.to_le_bytes());
    b[at + 4..at + 8].copy_from_slice(&1_000_000i32.to_le_bytes());
    assert!(too_large(
        read_mat_arrays(&b, &Limits::default()).unwrap_err()
    ));
    // Within the limit but inconsistent with the data present.
    b[at..at + 4].copy_from_slice(&3i32.to_le_bytes());
    b[at + 4..at + 8].copy_from_slice(&1i32.to_le_bytes());
    let e = read_mat_arrays(&b, &Limits::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("need 3 values"), "{e}");
}
