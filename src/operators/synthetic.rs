//! A stand-in for the simulator in tests and benchmarks: a driven damped oscillator
//! x'' + 2 zeta omega x' + omega^2 x = omega^2 eta(t), with eta a random sum of sinusoids, solved by RK4.
//! The response is stored as heave (m); its initial state goes in the IC slots of heave (1) and its rate (4).
use std::collections::BTreeMap;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::dataset::{Dataset, Response};

#[derive(Debug, Clone)]
pub struct OscillatorConfig {
    pub records: usize,
    pub nt: usize,
    pub dt_s: f64,
    pub omega_rad_s: f64,
    pub zeta: f64,
    /// Sinusoids per record, frequencies uniform in [0.4, 1.6] omega, amplitudes uniform in [0, 1] m.
    pub components: usize,
    /// Random initial displacement and velocity (the varying-IC form) instead of rest.
    pub varying_ic: bool,
    pub seed: u64,
}

impl Default for OscillatorConfig {
    fn default() -> Self {
        OscillatorConfig {
            records: 100,
            nt: 64,
            dt_s: 0.5,
            omega_rad_s: 1.0,
            zeta: 0.1,
            components: 4,
            varying_ic: false,
            seed: 7,
        }
    }
}

/// Generates `records` records; `split` is left `None` (the trainer then splits 80/10/10).
pub fn driven_oscillator(cfg: &OscillatorConfig) -> Dataset {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let (w0, z) = (cfg.omega_rad_s, cfg.zeta);
    let t: Vec<f64> = (0..cfg.nt).map(|i| i as f64 * cfg.dt_s).collect();
    let mut eta = Vec::with_capacity(cfg.records * cfg.nt);
    let mut heave = Vec::with_capacity(cfg.records * cfg.nt);
    let mut ic = Vec::with_capacity(cfg.records * 6);
    for _ in 0..cfg.records {
        let comps: Vec<(f64, f64, f64)> = (0..cfg.components)
            .map(|_| {
                (
                    rng.gen_range(0.0..1.0),
                    rng.gen_range(0.4..1.6) * w0,
                    rng.gen_range(0.0..std::f64::consts::TAU),
                )
            })
            .collect();
        let force = |s: f64| {
            comps
                .iter()
                .map(|&(a, w, p)| a * (w * s + p).cos())
                .sum::<f64>()
        };
        let (mut x, mut v) = if cfg.varying_ic {
            (rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0))
        } else {
            (0.0, 0.0)
        };
        ic.extend_from_slice(&[0.0, x as f32, 0.0, 0.0, v as f32, 0.0]);
        let accel = |s: f64, x: f64, v: f64| w0 * w0 * (force(s) - x) - 2.0 * z * w0 * v;
        for &s in &t {
            eta.push(force(s) as f32);
            heave.push(x as f32);
            let h = cfg.dt_s;
            let (k1x, k1v) = (v, accel(s, x, v));
            let (k2x, k2v) = (
                v + 0.5 * h * k1v,
                accel(s + 0.5 * h, x + 0.5 * h * k1x, v + 0.5 * h * k1v),
            );
            let (k3x, k3v) = (
                v + 0.5 * h * k2v,
                accel(s + 0.5 * h, x + 0.5 * h * k2x, v + 0.5 * h * k2v),
            );
            let (k4x, k4v) = (v + h * k3v, accel(s + h, x + h * k3x, v + h * k3v));
            x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
            v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        }
    }
    let mut responses = BTreeMap::new();
    responses.insert(Response::Heave, heave);
    Dataset {
        t,
        eta,
        responses,
        ic,
        hs: vec![1.0; cfg.records],
        tz: vec![std::f64::consts::TAU / w0; cfg.records],
        seed: (0..cfg.records as i64).collect(),
        split: None,
    }
}
