//! `seakeep mooring` end to end: line #1 of the layout (160 deg, 1,637.4 m from its anchor, fairlead 10 m
//! deep) moved 2 m along its own line at 10 s is the single line of the MoorDyn fixture rotated, so the
//! command's tension history must match MoorDyn 2.7.2's (tests/fixtures/mooring/surge2m_10s.csv) within
//! the issue's tolerances; bad motion files are refused with a message naming the problem.
use std::f64::consts::PI;
use std::process::Command;

const FIX: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/mooring");

fn ramp(t: f64, te: f64) -> f64 {
    let r = (t / te).clamp(0.0, 1.0);
    r.powi(3) * (6.0 * r * r - 15.0 * r + 10.0)
}

fn harmonic_amplitude(t: &[f64], y: &[f64], period: f64, t0: f64) -> (f64, f64) {
    let w = 2.0 * PI / period;
    let (mut m, mut s, mut c, mut n) = (0.0, 0.0, 0.0, 0.0);
    for (&ti, &yi) in t.iter().zip(y) {
        if ti >= t0 {
            m += yi;
            n += 1.0;
        }
    }
    m /= n;
    for (&ti, &yi) in t.iter().zip(y) {
        if ti >= t0 {
            s += (yi - m) * (w * ti).sin();
            c += (yi - m) * (w * ti).cos();
        }
    }
    // whole periods after t0: the sums are the Fourier coefficients
    (m, 2.0 * s.hypot(c) / n)
}

/// `seakeep mooring <args>`, which must succeed (its stderr shown when it does not).
fn mooring(args: &[&std::ffi::OsStr]) {
    let run = Command::new(env!("CARGO_BIN_EXE_seakeep"))
        .arg("mooring")
        .args(args)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
}

fn read_two(path: &std::path::Path, col: usize) -> (Vec<f64>, Vec<f64>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut t = Vec::new();
    let mut y = Vec::new();
    for line in text.lines().skip(1) {
        let c: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        t.push(c[0]);
        y.push(c[col]);
    }
    (t, y)
}

#[test]
fn line_one_moved_along_itself_matches_moordyn() {
    let dir = tempfile::tempdir().unwrap();
    let motion = dir.path().join("motion.csv");
    let (period, amp) = (10.0, 2.0);
    let az = 160f64.to_radians();
    // away from the anchor, which lies along the line's azimuth
    let (ux, uy) = (-az.cos(), -az.sin());
    let mut text = String::from("t,x,y,z\n");
    for k in 0..=1200 {
        let t = k as f64 * 0.05;
        let d = amp * ramp(t, period) * (2.0 * PI * t / period).sin();
        text.push_str(&format!("{t:.2},{},{},0\n", d * ux, d * uy));
    }
    std::fs::write(&motion, text).unwrap();
    // the fixture's discretisation (40 uniform segments, BA 1e7 N s)
    let opts = r#"{"segments": 40, "refined_top_m": null, "internal_damping_ns": 1e7}"#;
    let out = dir.path().join("tension.csv");
    mooring(&[
        "--motion".as_ref(),
        motion.as_os_str(),
        "--line".as_ref(),
        "1".as_ref(),
        "--line-options".as_ref(),
        opts.as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    let (t, ours) = read_two(&out, 1);
    let (tm, theirs) = read_two(&std::path::Path::new(FIX).join("surge2m_10s.csv"), 4);
    let (m1, a1) = harmonic_amplitude(&t, &ours, period, 30.0);
    let (m2, a2) = harmonic_amplitude(&tm, &theirs, period, 30.0);
    let a2 = a2 / 1e3;
    let m2 = m2 / 1e3;
    eprintln!(
        "seakeep mooring: mean {m1:.1} kN, amplitude {a1:.1} kN; MoorDyn {m2:.1} kN, {a2:.1} kN"
    );
    assert!((m1 / m2 - 1.0).abs() < 0.01);
    assert!((a1 / a2 - 1.0).abs() < 0.05);

    // quasi-static: the catenary's tension, whose amplitude is far below the dynamic one at 10 s
    let out_qs = dir.path().join("tension_qs.csv");
    mooring(&[
        "--model".as_ref(),
        "quasi-static".as_ref(),
        "--motion".as_ref(),
        motion.as_os_str(),
        "--out".as_ref(),
        out_qs.as_os_str(),
    ]);
    let (tq, qs) = read_two(&out_qs, 1);
    assert!((qs[0] - 1000.0).abs() < 1.0, "pretension {}", qs[0]);
    let (_, aq) = harmonic_amplitude(&tq, &qs, period, 30.0);
    eprintln!(
        "quasi-static amplitude {aq:.1} kN: dynamic / quasi-static {:.2}",
        a1 / aq
    );
    assert!(
        a1 / aq > 2.0,
        "line dynamics should amplify the 10 s tension ({a1} vs {aq})"
    );
}

#[test]
fn bad_motion_files_are_refused_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        ("t,surge,heave\n0,0,0\n0.2,0,0\n", "pitch"),
        ("t,x,y,z\n0,0,0,0\n0.2,0,0\n", "row 3"),
        ("t,x,y,z\n0,0,0,0\n0.2,nan,0,0\n", "not a finite"),
        ("t,x,y,z\n0,0,0,0\n0.2,0,0,0\n0.5,0,0,0\n", "uniform"),
        ("t,a\n0,1\n0.2,2\n", "surge, heave, pitch"),
    ];
    for (k, (text, expect)) in cases.iter().enumerate() {
        let motion = dir.path().join(format!("m{k}.csv"));
        std::fs::write(&motion, text).unwrap();
        let out = dir.path().join(format!("o{k}.csv"));
        let run = Command::new(env!("CARGO_BIN_EXE_seakeep"))
            .args(["mooring", "--motion"])
            .arg(&motion)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "case {k} should fail");
        assert!(err.contains(expect), "case {k}: {err}");
        assert!(!out.exists(), "case {k} left an output file");
    }
}
