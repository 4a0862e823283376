//! Hydrodynamic database and Cummins model against independent values: Ogilvie's relations give
//! back WAMIT's A(w), B(w); free decays give the natural periods implied by (M + A) and C; regular
//! waves reproduce the WAMIT RAOs of semisub.4 (which were computed by WAMIT, not by this code).
use seakeep::sea::*;
use std::f64::consts::PI;

fn db() -> HydroDatabase {
    HydroDatabase::mss_semisub().unwrap()
}

fn linear_config() -> SimConfig {
    SimConfig {
        drag: false,
        drift: false,
        mooring: None,
        ..SimConfig::default()
    }
}

/// No drag or drift, moored by quasi-static catenaries.
fn quasi_static_config() -> SimConfig {
    SimConfig {
        drag: false,
        drift: false,
        mooring: Some(MooringConfig {
            model: MooringModel::QuasiStatic,
            ..MooringConfig::default()
        }),
        ..SimConfig::default()
    }
}

#[test]
fn database_dimensional_values_match_published_facts() {
    let d = db();
    // physics.md section 3 (from semisub.frc, .hst, .1)
    assert!((d.mass[0][0] - 51_979_800.0).abs() < 1.0);
    assert!((d.hydrostatic[2][2] / 9.785e6 - 1.0).abs() < 1e-3);
    assert!((d.hydrostatic[4][4] / 2.819e9 - 1.0).abs() < 1e-3);
    assert!((d.added_mass_infinite[2][2] / 5.93e7 - 1.0).abs() < 2e-3);
    assert!((d.added_mass_infinite[0][0] / 7.36e6 - 1.0).abs() < 2e-3);
    assert_eq!(d.omega_rad_s.len(), 29);
    assert_eq!(d.excitation.len(), 29);
    assert!(!d.drift.is_empty() && !d.rao.is_empty());
}

#[test]
fn user_wamit_set_loads_from_a_directory() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/platforms/mss-semisub");
    let from_dir = HydroDatabase::load_dir(&dir, "semisub", WamitUnits::default()).unwrap();
    let embedded = db();
    assert_eq!(from_dir.added_mass, embedded.added_mass);
    assert_eq!(from_dir.excitation, embedded.excitation);
    let err = HydroDatabase::load_dir(&dir, "nosuch", WamitUnits::default()).unwrap_err();
    assert!(err.to_string().contains("nosuch.1"), "{err}");
}

#[test]
fn malformed_wamit_file_reports_file_and_line() {
    let dir = std::env::temp_dir().join(format!("seakeep-wamit-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/platforms/mss-semisub");
    for ext in ["1", "3", "hst", "frc"] {
        std::fs::copy(
            src.join(format!("semisub.{ext}")),
            dir.join(format!("bad.{ext}")),
        )
        .unwrap();
    }
    let one = std::fs::read_to_string(src.join("semisub.1")).unwrap();
    let mut lines: Vec<&str> = one.lines().collect();
    lines[4] = "  0.450000E+01     1     x  7.972324E+03";
    std::fs::write(dir.join("bad.1"), lines.join("\n")).unwrap();
    let err = HydroDatabase::load_dir(&dir, "bad", WamitUnits::default()).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("bad.1") && msg.contains("line 5") && msg.contains("'x'"),
        "{msg}"
    );
    // a set without .9 and .4 loads (no drift, no RAOs) and still simulates
    std::fs::copy(src.join("semisub.1"), dir.join("bad.1")).unwrap();
    let no_drift = HydroDatabase::load_dir(&dir, "bad", WamitUnits::default()).unwrap();
    assert!(no_drift.drift.is_empty() && no_drift.rao.is_empty());
    let sim = Simulator::new(no_drift, SimConfig::default()).unwrap();
    let r = sim
        .record(
            3.5,
            8.5,
            1,
            InitialConditions::Zero,
            &SpectrumOptions::default(),
        )
        .unwrap();
    assert!(r.surge_m.iter().all(|x| x.is_finite()));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn retardation_kernel_reproduces_a_and_b_by_ogilvie() {
    let d = db();
    let k = RetardationKernel::new(
        &d,
        SimConfig::default().kernel_dtau_s,
        SimConfig::default().memory_s,
    );
    for (dof, m) in [(0usize, 0usize), (1, 2), (2, 4)] {
        let bmax = d.damping.iter().map(|x| x[m][m].abs()).fold(0.0, f64::max);
        let (mut ea, mut eb) = (0.0f64, 0.0f64);
        for (i, &w) in d.omega_rad_s.iter().enumerate() {
            let (a, b) = k.ogilvie(w);
            let a_rebuilt = a[dof][dof];
            let a_wamit = d.added_mass[i][m][m];
            // surge: A11 falls to 3 % of the mass at high frequency, so compare with M + A
            let scale = if m == 0 {
                a_wamit + d.mass[m][m]
            } else {
                a_wamit
            };
            ea = ea.max(((a_rebuilt - a_wamit) / scale).abs());
            eb = eb.max(((b[dof][dof] - d.damping[i][m][m]) / bmax).abs());
        }
        let a_inf = k.added_mass_infinite[dof][dof];
        let da_inf = a_inf / d.added_mass_infinite[m][m] - 1.0;
        println!(
            "mode {}: fitted A_inf {a_inf:.4e} ({:+.2} % from PER = 0)",
            m + 1,
            100.0 * da_inf
        );
        assert!(da_inf.abs() < 0.1);
        println!(
            "mode {}: max |dA| {:.2} %, max |dB| {:.2} % of max B",
            m + 1,
            100.0 * ea,
            100.0 * eb
        );
        assert!(ea < 0.05, "mode {}: A error {ea}", m + 1);
        assert!(eb < 0.05, "mode {}: B error {eb}", m + 1);
    }
}

/// Natural frequency of one mode from the database: omega^2 (m_eff(omega)) = c, iterated on A(omega).
fn natural_period(mass: impl Fn(f64) -> f64, c: f64) -> f64 {
    let mut w = (c / mass(0.3)).sqrt();
    for _ in 0..100 {
        w = (c / mass(w)).sqrt();
    }
    2.0 * PI / w
}

fn a_at(d: &HydroDatabase, i: usize, j: usize, w: f64) -> f64 {
    d.interp_matrix(&d.added_mass, i, j, w)
}

/// Mean period from up-crossings of the mean-removed signal.
fn period_from_crossings(x: &[f64], dt: f64) -> f64 {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    let mut ups = Vec::new();
    for k in 1..x.len() {
        let (a, b) = (x[k - 1] - mean, x[k] - mean);
        if a < 0.0 && b >= 0.0 {
            ups.push((k - 1) as f64 * dt + dt * a / (a - b));
        }
    }
    assert!(ups.len() >= 3, "too few crossings");
    (ups[ups.len() - 1] - ups[0]) / (ups.len() - 1) as f64
}

fn decay(sim: &Simulator, init: InitialState, seconds: f64) -> MotionHistory {
    let n = (seconds / sim.config.dt_s) as usize;
    let zero = ForceHistory {
        fluid_velocity: Vec::new(),
        surge_damping_n_s_m: Vec::new(),
        force: [vec![0.0; n + 1], vec![0.0; n + 1], vec![0.0; n + 1]],
    };
    sim.model
        .simulate(&zero, sim.mooring.as_ref(), init, n, 4)
        .unwrap()
}

/// The period (from up-crossings at 0.2 s sampling) of a free decay over `seconds` from rest with
/// degree of freedom `dof` (0 surge, 1 heave, 2 pitch) displaced by `x0`.
fn decay_period(sim: &Simulator, dof: usize, x0: f64, seconds: f64) -> f64 {
    let mut x = [0.0; 3];
    x[dof] = x0;
    let h = decay(sim, InitialState { x, v: [0.0; 3] }, seconds);
    period_from_crossings(&h.x[dof], 0.2)
}

#[test]
fn free_decay_gives_heave_and_pitch_natural_periods() {
    let d = db();
    let sim = Simulator::new(d.clone(), linear_config()).unwrap();
    let t3 = natural_period(|w| d.mass[2][2] + a_at(&d, 2, 2, w), d.hydrostatic[2][2]);
    let t3_sim = decay_period(&sim, 1, 1.0, 240.0);
    println!("heave: frequency domain {t3:.2} s, free decay {t3_sim:.2} s (published 22.0 s)");
    assert!((t3_sim / t3 - 1.0).abs() < 0.02);
    assert!((t3_sim / 22.0 - 1.0).abs() < 0.03);
    // pitch, free floating: surge has no stiffness, so the coupled inertia is
    // I55 + A55 - (M15 + A15)^2 / (M11 + A11)
    let m_eff = |w: f64| {
        let m15 = d.mass[0][4] + a_at(&d, 0, 4, w);
        d.mass[4][4] + a_at(&d, 4, 4, w) - m15 * m15 / (d.mass[0][0] + a_at(&d, 0, 0, w))
    };
    let t5 = natural_period(m_eff, d.hydrostatic[4][4]);
    let t5_sim = decay_period(&sim, 2, 2f64.to_radians(), 250.0);
    println!("pitch: frequency domain {t5:.2} s, free decay {t5_sim:.2} s (published 40.5 s)");
    assert!((t5_sim / t5 - 1.0).abs() < 0.03);
    assert!((t5_sim / 40.5 - 1.0).abs() < 0.04);
}

#[test]
fn moored_surge_decay_gives_period_of_mooring_stiffness() {
    let d = db();
    let sim = Simulator::new(d.clone(), quasi_static_config()).unwrap();
    let m = sim.mooring.as_ref().unwrap();
    let k11 = {
        let a = m.load_direct([-0.05, 0.0, 0.0]).unwrap().force[0];
        let b = m.load_direct([0.05, 0.0, 0.0]).unwrap().force[0];
        -(b - a) / 0.1
    };
    let t1 = natural_period(|w| d.mass[0][0] + a_at(&d, 0, 0, w), k11);
    let t1_sim = decay_period(&sim, 0, 2.0, 700.0);
    println!(
        "surge: K11 {:.1} kN/m, implied {t1:.1} s, free decay {t1_sim:.1} s",
        k11 / 1e3
    );
    assert!((t1_sim / t1 - 1.0).abs() < 0.03);
}

/// Least squares of x(t) on the given basis functions.
fn lsq(ts: &[f64], x: &[f64], basis: &[&dyn Fn(f64) -> f64]) -> Vec<f64> {
    let n = basis.len();
    let mut a = vec![vec![0.0; n + 1]; n];
    for (t, xv) in ts.iter().zip(x) {
        let phi: Vec<f64> = basis.iter().map(|f| f(*t)).collect();
        for i in 0..n {
            for j in 0..n {
                a[i][j] += phi[i] * phi[j];
            }
            a[i][n] += phi[i] * xv;
        }
    }
    for c in 0..n {
        let p = (c..n)
            .max_by(|&i, &j| a[i][c].abs().total_cmp(&a[j][c].abs()))
            .unwrap();
        a.swap(c, p);
        for r in 0..n {
            if r != c {
                let f = a[r][c] / a[c][c];
                let pivot = a[c].clone();
                for (x, p) in a[r].iter_mut().zip(pivot).skip(c) {
                    *x -= f * p;
                }
            }
        }
    }
    (0..n).map(|i| a[i][n] / a[i][i]).collect()
}

#[test]
fn regular_waves_reproduce_wamit_raos() {
    let d = db();
    let sim = Simulator::new(d.clone(), linear_config()).unwrap();
    let dt = sim.config.dt_s;
    let (ramp, t_end) = (300.0, 1400.0);
    let n = (t_end / dt) as usize;
    // free-floating natural frequencies, for the transient terms of the fit
    let w3 = 2.0 * PI / natural_period(|w| d.mass[2][2] + a_at(&d, 2, 2, w), d.hydrostatic[2][2]);
    let w5 = 2.0 * PI / 40.5;
    let mut worst = [0.0f64; 3];
    for &(w, rao) in d
        .rao
        .iter()
        .filter(|(w, _)| (2.0 * PI / 20.01..=2.0 * PI / 5.99).contains(w))
    {
        let x = excitation_rad_s(&d, w);
        let r = |t: f64| {
            if t < ramp {
                0.5 * (1.0 - (PI * t / ramp).cos())
            } else {
                1.0
            }
        };
        let force = ForceHistory {
            fluid_velocity: Vec::new(),
            surge_damping_n_s_m: Vec::new(),
            force: std::array::from_fn(|k| {
                (0..=n)
                    .map(|j| {
                        let t = j as f64 * dt;
                        r(t) * (x[k] * Complex::from_polar(1.0, w * t)).re
                    })
                    .collect()
            }),
        };
        let h = sim
            .model
            .simulate(&force, None, InitialState::default(), n, 4)
            .unwrap();
        let ts: Vec<f64> = (0..h.x[0].len()).map(|k| k as f64 * 0.2).collect();
        let from = ts.iter().position(|t| *t >= 400.0).unwrap();
        let mut line = format!("T {:5.2} s:", 2.0 * PI / w);
        for (dof, mode) in [(0usize, 0usize), (1, 2), (2, 4)] {
            let (c, s) = (move |t: f64| (w * t).cos(), move |t: f64| (w * t).sin());
            let wn = if dof == 1 { w3 } else { w5 };
            let (cn, sn) = (move |t: f64| (wn * t).cos(), move |t: f64| (wn * t).sin());
            let one = |_t: f64| 1.0;
            let lin = |t: f64| t;
            let coef = lsq(
                &ts[from..],
                &h.x[dof][from..],
                &[&c, &s, &cn, &sn, &one, &lin],
            );
            let got = Complex::new(coef[0], -coef[1]);
            let want = rao[mode];
            let err = (got.abs() / want.abs() - 1.0).abs();
            let dphase =
                ((got.arg() - want.arg() + 3.0 * PI).rem_euclid(2.0 * PI) - PI).to_degrees();
            worst[dof] = worst[dof].max(err);
            line += &format!(
                " mode {}: |RAO| {:.4e} vs {:.4e} ({:+.2} %, {:+.1} deg)",
                mode + 1,
                got.abs(),
                want.abs(),
                100.0 * (got.abs() / want.abs() - 1.0),
                dphase
            );
            assert!(dphase.abs() < 5.0, "{line}");
        }
        println!("{line}");
        assert!(worst.iter().all(|e| *e < 0.05), "{line}");
    }
    println!("worst amplitude errors surge/heave/pitch: {worst:?}");
}

#[test]
fn quadratic_drag_bounds_heave_at_resonance() {
    // B33 is nearly zero near 20-22 s, so without viscous damping a regular wave at the heave
    // natural period drives a response that keeps growing; with the drag model it saturates.
    let d = db();
    let w = 2.0 * PI / natural_period(|w| d.mass[2][2] + a_at(&d, 2, 2, w), d.hydrostatic[2][2]);
    let x = excitation_rad_s(&d, w);
    let run = |drag: bool| {
        let cfg = SimConfig {
            drag,
            drift: false,
            mooring: None,
            ..SimConfig::default()
        };
        let sim = Simulator::new(d.clone(), cfg).unwrap();
        let n = (2400.0 / sim.config.dt_s) as usize;
        let force = ForceHistory {
            fluid_velocity: Vec::new(),
            surge_damping_n_s_m: Vec::new(),
            force: std::array::from_fn(|k| {
                (0..=n)
                    .map(|j| (x[k] * Complex::from_polar(1.0, w * j as f64 * sim.config.dt_s)).re)
                    .collect()
            }),
        };
        let h = sim
            .model
            .simulate(&force, None, InitialState::default(), n, 4)
            .unwrap();
        let max_in = |a: f64, b: f64| {
            h.x[1][(a / 0.2) as usize..(b / 0.2) as usize]
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()))
        };
        (max_in(1200.0, 1800.0), max_in(1800.0, 2400.0))
    };
    let (free_early, free_late) = run(false);
    let (drag_early, drag_late) = run(true);
    println!("heave at resonance, 1 m waves: no drag {free_early:.2} -> {free_late:.2} m, drag {drag_early:.2} -> {drag_late:.2} m");
    assert!(
        free_late > 1.2 * free_early,
        "undamped resonance should still be growing"
    );
    assert!(
        (drag_late / drag_early - 1.0).abs() < 0.05,
        "drag must bound the response"
    );
    assert!(drag_late < 0.6 * free_late && drag_late < 5.0);
}

/// Dynamic lines in still water: slow surge decays at the period of the catenaries' stiffness, and the
/// lines' drag damps it. Reference (shared/reference/physics.md, an estimate from MoorDyn runs of this
/// chain): about 0.6 % of critical in still water. Started from x = 0 with a surge velocity, since the
/// lines start at rest in their x = 0 shape.
#[test]
fn dynamic_lines_give_surge_period_and_line_damping() {
    let d = db();
    let quasi = Simulator::new(d.clone(), quasi_static_config()).unwrap();
    let dynamic = Simulator::new(
        d.clone(),
        SimConfig {
            drag: false,
            drift: false,
            ..SimConfig::default()
        },
    )
    .unwrap();
    assert!(dynamic.mooring.as_ref().unwrap().is_dynamic());
    let init = InitialState {
        x: [0.0; 3],
        v: [0.08, 0.0, 0.0],
    };
    let hq = decay(&quasi, init, 900.0);
    let hd = decay(&dynamic, init, 900.0);
    let tq = period_from_crossings(&hq.x[0], 0.2);
    let td = period_from_crossings(&hd.x[0], 0.2);
    // logarithmic decrement over the positive peaks
    let peaks = |x: &[f64]| -> Vec<f64> {
        (1..x.len() - 1)
            .filter(|&i| x[i] > x[i - 1] && x[i] >= x[i + 1] && x[i] > 0.0)
            .map(|i| x[i])
            .collect()
    };
    let zeta = |x: &[f64]| {
        let p = peaks(x);
        let n = p.len() - 1;
        (p[0] / p[n]).ln() / n as f64 / (2.0 * std::f64::consts::PI)
    };
    let (zq, zd) = (zeta(&hq.x[0]), zeta(&hd.x[0]));
    println!(
        "surge decay: quasi-static {tq:.1} s (zeta {:.2} %), dynamic lines {td:.1} s (zeta {:.2} %)",
        zq * 100.0,
        zd * 100.0
    );
    assert!((td / tq - 1.0).abs() < 0.03, "period {td} vs {tq}");
    // radiation damping alone is tiny at 166 s; the lines add damping of the order of physics.md's 0.6 %
    assert!(
        zd > zq + 0.002 && zd < zq + 0.02,
        "line damping {zd} vs {zq}"
    );
}
