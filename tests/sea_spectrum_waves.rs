//! Spectrum and wave synthesis against the definitions: m0 = Hs^2/16, Tz = 2 pi sqrt(m0/m2),
//! and 4 std(eta) of synthesised records close to Hs.
use seakeep::sea::*;

fn moments(sea: &SeaState) -> (f64, f64) {
    // independent trapezoid quadrature on a fine grid out to 20 rad/s
    let dw = 1e-4;
    let (mut m0, mut m2) = (0.0, 0.0);
    for k in 1..200_000 {
        let w = k as f64 * dw;
        let s = sea.density(w);
        m0 += s * dw;
        m2 += s * w * w * dw;
    }
    (m0, m2)
}

#[test]
fn zeroth_moment_gives_hs_within_one_percent() {
    for gamma in [1.0, 2.0, 3.3, 5.0] {
        for (hs, tz) in [(0.5, 4.5), (5.5, 13.5), (2.5, 9.5), (11.5, 10.5)] {
            let opts = SpectrumOptions {
                gamma,
                dnv_gamma: false,
            };
            let sea = SeaState::from_hs_tz(hs, tz, &opts).unwrap();
            let (m0, _) = moments(&sea);
            let hs_m0 = 4.0 * m0.sqrt();
            assert!(
                (hs_m0 / hs - 1.0).abs() < 0.01,
                "gamma {gamma} Hs {hs} Tz {tz}: Hs from m0 = {hs_m0}"
            );
        }
    }
}

#[test]
fn tz_from_moments_matches_the_requested_tz() {
    // DNV's Tz/Tp fit is within about 0.5 % of 2 pi sqrt(m0/m2) for 1 <= gamma <= 5
    for gamma in [1.0, 3.3, 5.0] {
        let sea = SeaState::from_hs_tz(
            3.0,
            8.0,
            &SpectrumOptions {
                gamma,
                dnv_gamma: false,
            },
        )
        .unwrap();
        let (m0, m2) = moments(&sea);
        let tz = 2.0 * std::f64::consts::PI * (m0 / m2).sqrt();
        assert!(
            (tz / 8.0 - 1.0).abs() < 0.015,
            "gamma {gamma}: Tz from moments {tz}"
        );
    }
    // 3.3 gives Tp = 1.286 Tz (DNV-RP-C205)
    assert!((1.0 / tz_over_tp(3.3) - 1.286).abs() < 0.001);
}

#[test]
fn dnv_gamma_rule_follows_tp_over_sqrt_hs() {
    assert_eq!(dnv_gamma(4.0, 7.0), 5.0); // t = 3.5
    assert_eq!(dnv_gamma(1.0, 6.0), 1.0); // t = 6
    assert!((dnv_gamma(4.0, 8.0) - (5.75f64 - 1.15 * 4.0).exp()).abs() < 1e-12);
    let opts = SpectrumOptions {
        gamma: 3.3,
        dnv_gamma: true,
    };
    let sea = SeaState::from_hs_tz(10.5, 9.5, &opts).unwrap();
    // self-consistent: gamma = rule(Hs, Tp(gamma))
    assert!(
        (sea.gamma - dnv_gamma(10.5, sea.tp_s)).abs() < 1e-6,
        "{sea:?}"
    );
    assert!(SeaState::from_hs_tz(5.5, 0.5, &SpectrumOptions::default()).is_err());
}

#[test]
fn synthesised_records_have_four_std_close_to_hs() {
    let sim = Simulator::mss_default().unwrap();
    let sea = SeaState::from_hs_tz(5.5, 9.5, &SpectrumOptions::default()).unwrap();
    let n = sim.config.nt;
    let mut var = 0.0;
    let records = 120;
    for seed in 0..records {
        let comps = sim.components(&sea, seed);
        // the discrete spectrum holds the variance of the continuous one (band 0.05-4 rad/s)
        assert!((4.0 * comps.variance_m2().sqrt() / 5.5 - 1.0).abs() < 0.01);
        let (eta, _) = sim.wave_forcing(&comps, 4 * n);
        let e: Vec<f64> = eta[..n].to_vec();
        let mean = e.iter().sum::<f64>() / e.len() as f64;
        var += e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / e.len() as f64;
    }
    let hs = 4.0 * (var / records as f64).sqrt();
    // 120 records of 200 s: the scatter of the mean variance is about 2 %, of Hs about 1 %
    assert!((hs / 5.5 - 1.0).abs() < 0.03, "4 std(eta) = {hs}");
}

#[test]
fn synthesis_matches_the_component_sum() {
    let sim = Simulator::mss_default().unwrap();
    let sea = SeaState::from_hs_tz(2.5, 6.5, &SpectrumOptions::default()).unwrap();
    // Parseval: over one full period of the grid the variance is exactly sum A^2 / 2
    let comps = sim.components(&sea, 5);
    let (full, _) = sim.wave_forcing(&comps, 100);
    let var = full.iter().map(|x| x * x).sum::<f64>() / full.len() as f64;
    assert!(
        (var / comps.variance_m2() - 1.0).abs() < 1e-6,
        "{var} vs {}",
        comps.variance_m2()
    );
    let comps = sim.components(&sea, 11);
    let (eta, force) = sim.wave_forcing(&comps, 2000);
    for j in [0usize, 137, 499] {
        let t = j as f64 * sim.config.output_dt_s;
        let direct: f64 = comps
            .amplitude
            .iter()
            .enumerate()
            .map(|(i, a)| a.abs() * (comps.omega(i) * t + a.arg()).cos())
            .sum();
        assert!(
            (eta[j] - direct).abs() < 1e-7,
            "t {t}: fft {} direct {direct}",
            eta[j]
        );
    }
    // the heave force between output samples (cubic interpolation) against the direct sum of
    // Re{X3 a e^{i w t}} with X3 from the database; drift is second order and small at Hs 2.5 m
    let sim_lin = Simulator::new(
        HydroDatabase::mss_semisub().unwrap(),
        SimConfig {
            drift: false,
            ..SimConfig::default()
        },
    )
    .unwrap();
    let (_, force) = (force, sim_lin.wave_forcing(&comps, 2000).1);
    let db = HydroDatabase::mss_semisub().unwrap();
    let x3: Vec<Complex> = (0..comps.amplitude.len())
        .map(|i| excitation_rad_s(&db, comps.omega(i))[1])
        .collect();
    let scale = force.force[1].iter().map(|f| f * f).sum::<f64>().sqrt()
        / (force.force[1].len() as f64).sqrt();
    for j in [1usize, 2, 3, 777, 1999] {
        let t = j as f64 * sim.config.dt_s;
        let direct: f64 = comps
            .amplitude
            .iter()
            .enumerate()
            .map(|(i, a)| (x3[i] * *a * Complex::from_polar(1.0, comps.omega(i) * t)).re)
            .sum();
        let err = (force.force[1][j] - direct).abs() / scale;
        assert!(
            err < 1e-3,
            "t {t}: interpolated {} direct {direct} (rms {scale})",
            force.force[1][j]
        );
    }
}

#[test]
fn drag_element_kinematics_are_airy_deep_water_velocities() {
    // u = sum A w e^{kz} cos(w t - k x + theta), w = -sum A w e^{kz} sin(w t - k x + theta), k = w^2/g
    let sim = Simulator::mss_default().unwrap();
    let sea = SeaState::from_hs_tz(5.5, 9.5, &SpectrumOptions::default()).unwrap();
    let comps = sim.components(&sea, 21);
    let (_, force) = sim.wave_forcing(&comps, 1000);
    assert_eq!(force.fluid_velocity.len(), sim.model.drag.len());
    for (e, el) in sim.model.drag.iter().enumerate() {
        let u = &force.fluid_velocity[e];
        let rms = (u.iter().map(|v| v * v).sum::<f64>() / u.len() as f64).sqrt();
        for j in [0usize, 3, 501, 1000] {
            let t = j as f64 * sim.config.dt_s;
            let direct: f64 = comps
                .amplitude
                .iter()
                .enumerate()
                .map(|(i, a)| {
                    let w = comps.omega(i);
                    let k = w * w / 9.81;
                    let ph = w * t - k * el.x_m + a.arg();
                    let amp = a.abs() * w * (k * el.z_m).exp();
                    if el.vertical {
                        -amp * ph.sin()
                    } else {
                        amp * ph.cos()
                    }
                })
                .sum();
            assert!(
                (u[j] - direct).abs() < 1e-3 * rms,
                "element {e} t {t}: {} vs {direct}",
                u[j]
            );
        }
    }
}
