//! Catenary solver against closed forms and an independent integration of the elastic line ODE;
//! the spread mooring's stiffness and the tension table against the direct solver.
use seakeep::sea::*;

fn chain() -> LineProperties {
    // the paper's chain: 154.53 kg/m, D = 158.76 mm, EA = 712.7e3 kN, 1700 m
    let w = (154.53 - 1025.0 * std::f64::consts::PI * 0.15876f64.powi(2) / 4.0) * 9.81;
    LineProperties {
        length_m: 1700.0,
        weight_n_m: w,
        ea_n: 712.7e6,
    }
}

/// Spans by RK4 integration of dx/ds = H/T (1 + T/EA), dz/ds = V(s)/T (1 + T/EA) along the
/// unstretched suspended length, plus the seabed part stretched by H/EA.
fn spans_by_integration(line: &LineProperties, h: f64, v: f64) -> (f64, f64) {
    let (l, w, ea) = (line.length_m, line.weight_n_m, line.ea_n);
    let ls = (v / w).min(l);
    let va = v - w * ls; // vertical tension at the lower end of the suspended part
    let f = |s: f64| {
        let vs = va + w * s;
        let t = h.hypot(vs);
        (h / t * (1.0 + t / ea), vs / t * (1.0 + t / ea))
    };
    let n = 20_000;
    let ds = ls / n as f64;
    let (mut x, mut z) = ((l - ls) * (1.0 + h / ea), 0.0);
    for k in 0..n {
        let s = k as f64 * ds;
        let (a, b, c) = (f(s), f(s + ds / 2.0), f(s + ds));
        x += ds / 6.0 * (a.0 + 4.0 * b.0 + c.0);
        z += ds / 6.0 * (a.1 + 4.0 * b.1 + c.1);
    }
    (x, z)
}

#[test]
fn suspended_line_matches_integrated_elastic_catenary() {
    let line = chain();
    let (h, v) = (2.0e6, line.weight_n_m * line.length_m + 3.0e5); // V > wL: no seabed contact
    let (xf, zf) = spans_by_integration(&line, h, v);
    let e = solve_catenary(&line, xf, zf, None).unwrap();
    assert!((e.h_n / h - 1.0).abs() < 1e-4, "H {} vs {h}", e.h_n);
    assert!((e.v_n / v - 1.0).abs() < 1e-4, "V {} vs {v}", e.v_n);
}

#[test]
fn line_on_seabed_matches_integrated_elastic_catenary() {
    let line = chain();
    for (h, v) in [(8.0e5, 6.0e5), (1.5e6, 9.0e5), (3.0e5, 3.5e5)] {
        let (xf, zf) = spans_by_integration(&line, h, v);
        let e = solve_catenary(&line, xf, zf, None).unwrap();
        assert!((e.h_n / h - 1.0).abs() < 1e-4, "H {} vs {h}", e.h_n);
        assert!((e.v_n / v - 1.0).abs() < 1e-4, "V {} vs {v}", e.v_n);
    }
}

#[test]
fn inextensible_limit_matches_closed_form_cosh_catenary() {
    let stiff = LineProperties {
        ea_n: 1e16,
        ..chain()
    };
    let w = stiff.weight_n_m;
    // seabed contact: z = a (cosh(x/a) - 1) from the touchdown point, a = H/w
    let (h, ls) = (9.0e5, 600.0);
    let a = h / w;
    let xs = a * (ls / a).asinh();
    let zf = a * ((xs / a).cosh() - 1.0);
    let xf = stiff.length_m - ls + xs;
    let e = solve_catenary(&stiff, xf, zf, None).unwrap();
    assert!(
        (e.h_n / h - 1.0).abs() < 1e-5 && (e.v_n / (w * ls) - 1.0).abs() < 1e-5,
        "{e:?}"
    );
    // fully suspended, anchor at the catenary's lowest point plus a bit: x from x0 to x0 + XF
    let (h, x0) = (2.0e6, 50.0);
    let a = h / w;
    let s_of = |x: f64| a * (x / a).sinh();
    // pick the far end so the arc length from x0 is the line length
    let mut x1 = x0 + 1000.0;
    for _ in 0..100 {
        let g = s_of(x1) - s_of(x0) - stiff.length_m;
        x1 -= g / (x1 / a).cosh();
    }
    let zf = a * ((x1 / a).cosh() - (x0 / a).cosh());
    let e = solve_catenary(&stiff, x1 - x0, zf, None).unwrap();
    assert!((e.h_n / h - 1.0).abs() < 1e-5, "{e:?}");
    assert!((e.v_n / (w * s_of(x1)) - 1.0).abs() < 1e-5, "{e:?}");
}

#[test]
fn mooring_stiffness_is_positive_and_grows_with_offset() {
    let m = MooringSystem::new(MooringConfig::default(), 1025.0, 9.81).unwrap();
    assert!((m.pretension_n().unwrap() / 1e6 - 1.0).abs() < 1e-6);
    let f0 = m.load_direct([0.0; 3]).unwrap();
    assert!(
        f0.force.iter().all(|f| f.abs() < 1.0),
        "equilibrium at x = 0: {f0:?}"
    );
    let k = |x: f64| {
        let a = m.load_direct([x - 0.05, 0.0, 0.0]).unwrap().force[0];
        let b = m.load_direct([x + 0.05, 0.0, 0.0]).unwrap().force[0];
        -(b - a) / 0.1
    };
    let ks: Vec<f64> = [0.0, 5.0, 10.0, 20.0, 30.0].iter().map(|&x| k(x)).collect();
    assert!(ks[0] > 0.0, "{ks:?}");
    assert!(
        ks.windows(2).all(|p| p[1] > p[0]),
        "stiffness must grow with offset: {ks:?}"
    );
    // symmetric: offset toward -x gives the same stiffness
    assert!((k(-10.0) / ks[2] - 1.0).abs() < 1e-3);
    // line #1 (upwave, 160 deg) tightens when the platform moves downwave (+x)
    let t = |x: f64| m.load_direct([x, 0.0, 0.0]).unwrap().tension_line1_n;
    assert!(t(10.0) > t(0.0) && t(0.0) > t(-10.0));
}

#[test]
fn tension_table_matches_direct_solver() {
    let m = MooringSystem::new(MooringConfig::default(), 1025.0, 9.81).unwrap();
    let mut worst: f64 = 0.0;
    for i in 0..200 {
        let u = i as f64 / 200.0;
        let x = [
            -30.0 + 60.0 * (u * 17.3).fract(),
            -4.0 + 8.0 * (u * 7.1).fract(),
            (-3.0 + 6.0 * (u * 3.7).fract()).to_radians(),
        ];
        let a = m.load(x).unwrap();
        let b = m.load_direct(x).unwrap();
        let rel = (a.tension_line1_n / b.tension_line1_n - 1.0).abs();
        worst = worst.max(rel);
        for d in 0..3 {
            let scale = if d == 2 { 1e5 } else { 1e3 };
            assert!(
                (a.force[d] - b.force[d]).abs() < scale,
                "{x:?} dof {d}: {} vs {}",
                a.force[d],
                b.force[d]
            );
        }
    }
    assert!(worst < 1e-3, "worst relative tension error {worst}");
}

#[test]
fn mooring_load_equals_the_sum_over_all_eight_lines() {
    let m = MooringSystem::new(MooringConfig::default(), 1025.0, 9.81).unwrap();
    assert_eq!(m.lines.len(), 8);
    let az: Vec<f64> = m.lines.iter().map(|l| l.azimuth_deg.round()).collect();
    assert_eq!(
        az,
        vec![160.0, 200.0, 250.0, 290.0, 340.0, 20.0, 70.0, 110.0]
    );
    // every line, rigid-body kinematics written out here: fairlead r' = R_y(theta) r + (x1, 0, x3)
    let total = |x: [f64; 3]| {
        let mut f = [0.0; 3];
        let mut t1 = 0.0;
        for (n, l) in m.lines.iter().enumerate() {
            let [xb, yb, zb] = l.fairlead_body_m;
            let (s, c) = x[2].sin_cos();
            let p = [x[0] + c * xb + s * zb, yb, x[1] - s * xb + c * zb];
            let d = [l.anchor_m[0] - p[0], l.anchor_m[1] - p[1]];
            let xf = (d[0] * d[0] + d[1] * d[1]).sqrt();
            let e = solve_catenary(&m.line, xf, p[2] - l.anchor_m[2], None).unwrap();
            let force = [e.h_n * d[0] / xf, -e.v_n];
            let arm = [p[0] - x[0], p[2] - x[1]];
            f[0] += force[0];
            f[1] += force[1];
            f[2] += arm[1] * force[0] - arm[0] * force[1];
            if n == 0 {
                t1 = e.tension_n();
            }
        }
        (f, t1)
    };
    let (f0, _) = total([0.0; 3]);
    for x in [[8.0, -1.0, 0.02], [-5.0, 2.0, -0.03]] {
        let (f, t1) = total(x);
        let got = m.load_direct(x).unwrap();
        for d in 0..3 {
            let want = f[d] - f0[d];
            assert!(
                (got.force[d] - want).abs() < 1e-6 * want.abs().max(1e3),
                "{x:?} dof {d}: {} vs {want}",
                got.force[d]
            );
        }
        assert!((got.tension_line1_n - t1).abs() < 1e-6 * t1);
    }
}

/// The pretension option (a platform variant): it reaches the mooring as the lines' top tension at rest,
/// stiffens the mooring when raised (the anchors move out, the lines straighten), stays out of the
/// options' record when it is the default, and is refused outside what the chain can hold.
#[test]
fn pretension_option_sets_the_lines_and_is_checked() {
    let default = SimOptions::default();
    assert_eq!(default.pretension_kn, 1000.0);
    let text = serde_json::to_value(&default).unwrap();
    assert!(text.get("pretension_kn").is_none(), "{text}");
    let mooring_of = |o: &SimOptions| {
        let c = o.to_config().unwrap().mooring.unwrap();
        MooringSystem::new(c, 1025.0, 9.81).unwrap()
    };
    let taut = SimOptions {
        pretension_kn: 1500.0,
        ..SimOptions::default()
    };
    assert_eq!(
        serde_json::to_value(&taut).unwrap()["pretension_kn"],
        1500.0
    );
    let (m0, m1) = (mooring_of(&default), mooring_of(&taut));
    assert!((m1.pretension_n().unwrap() / 1.5e6 - 1.0).abs() < 1e-6);
    assert!(m1.span0_m > m0.span0_m, "{} vs {}", m1.span0_m, m0.span0_m);
    let k = |m: &MooringSystem| {
        let a = m.load_direct([-0.05, 0.0, 0.0]).unwrap().force[0];
        let b = m.load_direct([0.05, 0.0, 0.0]).unwrap().force[0];
        -(b - a) / 0.1
    };
    assert!(k(&m1) > 1.2 * k(&m0), "{} vs {}", k(&m1), k(&m0));
    for bad in [0.0, -5.0, 8000.0, 1e6, f64::NAN] {
        let o = SimOptions {
            pretension_kn: bad,
            ..SimOptions::default()
        };
        let err = o.to_config().unwrap_err().to_string();
        assert!(err.contains("options.pretension_kn"), "{bad}: {err}");
    }
    let parsed: Result<SimOptions, _> = serde_json::from_str(r#"{"pretension": 1200}"#);
    assert!(parsed.is_err(), "unknown fields are refused");
}
