//! The simulator's radix-2 FFT (`src/sea/fft.rs`, this very file of the main crate) against rustfft 6
//! at the lengths the simulator uses, on one thread: the median of 7 rounds of repeated in-place
//! inverse transforms each, and the largest difference between the two answers.
//! `cargo run --release --manifest-path bench/fft/Cargo.toml` (or `make bench-fft`).
use std::time::Instant;

#[allow(dead_code)]
#[path = "../../../src/sea/fft.rs"]
mod fft;

use fft::{Complex, FftPlan};
use rustfft::num_complex::Complex64;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

fn main() {
    println!("length | seakeep (us) | rustfft (us) | seakeep / rustfft | largest difference");
    println!("---|---|---|---|---");
    // 32,768: the default period of the 0.05 s integration grid (record.rs `n_fft`); 8,192: the same
    // period on the 0.2 s output grid; 2,048: for scale.
    for n in [2048usize, 8192, 32768] {
        let plan = FftPlan::new(n);
        let input: Vec<Complex> = (0..n)
            .map(|k| Complex::new((k as f64 * 0.7).sin(), (k as f64 * 1.3).cos()))
            .collect();
        let theirs = rustfft::FftPlanner::<f64>::new().plan_fft_inverse(n);
        let mut scratch = vec![Complex64::new(0.0, 0.0); theirs.get_inplace_scratch_len()];
        let input64: Vec<Complex64> = input.iter().map(|z| Complex64::new(z.re, z.im)).collect();

        let mut a = input.clone();
        plan.inverse_unscaled(&mut a);
        let mut b = input64.clone();
        theirs.process_with_scratch(&mut b, &mut scratch);
        let diff = a
            .iter()
            .zip(&b)
            .map(|(x, y)| ((x.re - y.re).powi(2) + (x.im - y.im).powi(2)).sqrt())
            .fold(0.0, f64::max);

        let reps = (4_000_000 / n).max(20);
        let (mut ours, mut rust) = (Vec::new(), Vec::new());
        for _ in 0..7 {
            let mut d = input.clone();
            let t = Instant::now();
            for _ in 0..reps {
                plan.inverse_unscaled(&mut d);
            }
            ours.push(t.elapsed().as_secs_f64() / reps as f64 * 1e6);
            let mut d = input64.clone();
            let t = Instant::now();
            for _ in 0..reps {
                theirs.process_with_scratch(&mut d, &mut scratch);
            }
            rust.push(t.elapsed().as_secs_f64() / reps as f64 * 1e6);
        }
        let (o, r) = (median(ours), median(rust));
        println!("{n} | {o:.1} | {r:.1} | {:.2} | {diff:.1e}", o / r);
    }
}
