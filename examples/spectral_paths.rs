//! The ways to compute one FNO spectral layer in the time-major layout, side by side in one process, so
//! that `spectral_conv::dft_pays` and `rfft_pays_for` can be set from measurements of the CPU at hand: the truncated DFT as
//! matrix products, rfft/irfft along time on the time-major activation, and the reference layout's
//! rfft on `[batch, channels, time]`; forward only (prediction) and forward + backward (training).
//! The paths are written out here rather than called through `SpectralConv1d`, whose public entry
//! points pick the path themselves (`dft_pays`, `rfft_pays_for`) and whose unprepared form rebuilds
//! the weight block on every call: each closure is one algorithm with its operands precomputed, as the
//! prepared inference form has them, and the printed relative differences check they agree.
//! `cargo run --release --example spectral_paths -- [threads]` (env N: points, 1000; B: records, 16;
//! C: channels, 32; MODES: "12,25,50,100,200"; REPS: calls per median, 30).
use std::time::Instant;

use seakeep::bench::median;
use tch::{Device, Kind, Tensor};

fn env(name: &str, default: i64) -> i64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// `[2m, n]` rows cos then -sin; `[n, 2m]` the irfft of a spectrum zero past m (backward norm).
fn dft(n: i64, m: i64) -> (Tensor, Tensor) {
    let mut fwd = vec![0f32; (2 * m * n) as usize];
    let mut inv = vec![0f32; (2 * m * n) as usize];
    for k in 0..m {
        let c = if k == 0 || (n % 2 == 0 && k == n / 2) {
            1.0
        } else {
            2.0
        } / n as f64;
        for t in 0..n {
            let a = 2.0 * std::f64::consts::PI * (k * t % n) as f64 / n as f64;
            fwd[(k * n + t) as usize] = a.cos() as f32;
            fwd[((m + k) * n + t) as usize] = -a.sin() as f32;
            inv[(t * 2 * m + k) as usize] = (c * a.cos()) as f32;
            inv[(t * 2 * m + m + k) as usize] = (-c * a.sin()) as f32;
        }
    }
    (
        Tensor::from_slice(&fwd).view([2 * m, n]),
        Tensor::from_slice(&inv).view([n, 2 * m]),
    )
}

fn main() -> anyhow::Result<()> {
    let threads: i32 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(1);
    tch::set_num_threads(threads);
    let (n, b, c, reps) = (env("N", 1000), env("B", 16), env("C", 32), env("REPS", 30));
    let modes: Vec<i64> = std::env::var("MODES")
        .unwrap_or_else(|_| "12,25,50,100,200".into())
        .split(',')
        .filter_map(|s| s.parse().ok())
        .collect();
    println!("threads={threads} n={n} records={b} channels={c}; medians of {reps} calls, ms");
    println!(
        "{:>6} {:>9} {:>9} {:>9} {:>9} | {:>9} {:>9} {:>9}",
        "modes", "dft", "dft bf16", "rfft tm", "rfft ref", "dft f+b", "rfft f+b", "ref f+b"
    );
    let opts = (Kind::Float, Device::Cpu);
    for &m in &modes {
        let (fwd, inv) = dft(n, m);
        let block = Tensor::randn([m, 2 * c, 2 * c], opts) * 0.05;
        let h = Tensor::randn([n, b, c], opts);
        let bins = n / 2 + 1;
        // The DFT path as SpectralConv1d::dft_time_major.
        let dft_path = |h: &Tensor, fwd: &Tensor, block: &Tensor, inv: &Tensor| {
            let x = fwd
                .matmul(&h.reshape([n, b * c]))
                .view([2, m, b, c])
                .permute([1, 2, 0, 3])
                .reshape([m, b, 2 * c]);
            let y = x
                .bmm(block)
                .view([m, b, 2, c])
                .permute([2, 0, 1, 3])
                .reshape([2 * m, b * c]);
            inv.matmul(&y).view([n, b, c])
        };
        // rfft along time on the time-major activation.
        let rfft_tm = |h: &Tensor, block: &Tensor| {
            let x = h
                .reshape([n, b * c])
                .fft_rfft(Some(n), 0, "backward")
                .narrow(0, 0, m)
                .view_as_real() // [m, b c, 2]
                .view([m, b, c, 2])
                .permute([0, 1, 3, 2])
                .reshape([m, b, 2 * c]);
            let y = x
                .bmm(block)
                .view([m, b, 2, c])
                .permute([0, 1, 3, 2])
                .contiguous()
                .view_as_complex() // [m, b, c]
                .view([m, b * c]);
            let y = Tensor::cat(
                &[
                    y,
                    Tensor::zeros([bins - m, b * c], (Kind::ComplexFloat, Device::Cpu)),
                ],
                0,
            );
            y.fft_irfft(Some(n), 0, "backward").view([n, b, c])
        };
        // The reference layout: [b, c, n], rfft on the last axis (SpectralConv1d::forward_with).
        let rfft_ref = |h: &Tensor, block: &Tensor| {
            let x = h.permute([1, 2, 0]);
            let x_ft = x.fft_rfft(Some(n), -1, "backward").narrow(2, 0, m);
            let xr = x_ft
                .view_as_real()
                .permute([2, 0, 3, 1])
                .reshape([m, b, 2 * c]);
            let mixed = xr
                .bmm(block)
                .view([m, b, 2, c])
                .permute([1, 3, 0, 2])
                .contiguous()
                .view_as_complex();
            let zeros = Tensor::zeros([b, c, bins - m], (Kind::ComplexFloat, Device::Cpu));
            Tensor::cat(&[mixed, zeros], 2)
                .fft_irfft(Some(n), -1, "backward")
                .permute([2, 0, 1])
        };
        // Agreement of the three (f32).
        let a = tch::no_grad(|| dft_path(&h, &fwd, &block, &inv));
        let r = tch::no_grad(|| rfft_tm(&h, &block));
        let q = tch::no_grad(|| rfft_ref(&h, &block));
        let rel =
            |x: &Tensor| f64::try_from((x - &a).norm()).unwrap() / f64::try_from(a.norm()).unwrap();
        let time = |f: &dyn Fn()| {
            f();
            let mut t = Vec::new();
            for _ in 0..reps {
                let s = Instant::now();
                f();
                t.push(s.elapsed().as_secs_f64() * 1e3);
            }
            median(t)
        };
        let (fb, bb, ib, hb) = (
            fwd.to_kind(Kind::BFloat16),
            block.to_kind(Kind::BFloat16),
            inv.to_kind(Kind::BFloat16),
            h.to_kind(Kind::BFloat16),
        );
        let t_dft = time(&|| tch::no_grad(|| drop(dft_path(&h, &fwd, &block, &inv))));
        let t_dft16 = time(&|| tch::no_grad(|| drop(dft_path(&hb, &fb, &bb, &ib))));
        let t_tm = time(&|| tch::no_grad(|| drop(rfft_tm(&h, &block))));
        let t_ref = time(&|| tch::no_grad(|| drop(rfft_ref(&h, &block))));
        // Forward + backward: gradients to the activation and the block, as in training.
        let hg = h.detach().set_requires_grad(true);
        let bg = block.detach().set_requires_grad(true);
        let fb_time = |f: &dyn Fn() -> Tensor| {
            time(&|| {
                let y = f();
                y.square().sum(Kind::Float).backward();
            })
        };
        let t_dft_b = fb_time(&|| dft_path(&hg, &fwd, &bg, &inv));
        let t_tm_b = fb_time(&|| rfft_tm(&hg, &bg));
        let t_ref_b = fb_time(&|| rfft_ref(&hg, &bg));
        println!(
            "{m:>6} {t_dft:>9.3} {t_dft16:>9.3} {t_tm:>9.3} {t_ref:>9.3} | {t_dft_b:>9.3} {t_tm_b:>9.3} {t_ref_b:>9.3}   (rel. diff rfft tm {:.1e}, ref {:.1e})",
            rel(&r),
            rel(&q)
        );
    }
    Ok(())
}
