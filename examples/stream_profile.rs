//! Where a live stream's update spends its time (issue #17, part 2): one-record predictions of the
//! paper-preset FNOs the twin bench uses (50 modes; 501 for surge), timed alone, per libtorch thread
//! count, and against the same records batched, with the spectral weight blocks rebuilt on every call and
//! prepared once (`TrainedModel::prepare_for_inference`, as the server loads a model):
//! `cargo run --release --example stream_profile`.
use std::time::Instant;

use seakeep::bench::median;
use seakeep::dataset::Response;
use seakeep::operators::spectral_conv::SpectralConv1d;
use seakeep::operators::{self, Normalizer, TrainedModel};

fn main() -> anyhow::Result<()> {
    let nt = 1000;
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(50);
    let norm = Normalizer::identity(1);
    let eta: Vec<f32> = (0..nt).map(|i| (0.3 * i as f32).sin()).collect();
    for response in [Response::Heave, Response::Surge] {
        let p = operators::preset("fno", "paper", response, nt, false)?;
        let mut model = TrainedModel::new(&p.spec, response, norm.clone(), String::new())?;
        for (form, threads) in [
            ("rebuilt per call", 1),
            ("rebuilt per call", 2),
            ("prepared", 1),
            ("prepared", 2),
        ] {
            if form == "prepared" && !model.is_prepared() {
                model.prepare_for_inference();
            }
            tch::set_num_threads(threads);
            for batch in [1usize, 4] {
                let input: Vec<f32> = eta.iter().copied().cycle().take(nt * batch).collect();
                let _ = operators::predict(&model, &input, batch, None)?;
                let times: Vec<f64> = (0..reps)
                    .map(|_| {
                        let t = Instant::now();
                        let _ = operators::predict(&model, &input, batch, None);
                        t.elapsed().as_secs_f64() * 1e3
                    })
                    .collect();
                println!(
                    "{} ({} modes) {form}, threads {threads} batch {batch}: median {:.2} ms per call",
                    response.name(),
                    match &p.spec {
                        operators::ModelSpec::Fno(f) => f.modes,
                        _ => 0,
                    },
                    median(times)
                );
            }
        }
    }
    // One Fourier layer's pieces at the presets' sizes (width 32; 50 modes, 501 for surge; one record
    // of 1000 points), the same tensor calls as operators::spectral_conv, timed one by one.
    tch::set_num_threads(1);
    let _guard = tch::no_grad_guard();
    let (w, n) = (32i64, 1000i64);
    for m in [50i64, 501] {
        println!("one Fourier layer, width 32, {m} modes, one record:");
        let opts = (tch::Kind::Float, tch::Device::Cpu);
        let weight = tch::Tensor::rand([w, w, m, 2], opts);
        let x = tch::Tensor::rand([1, w, n], opts);
        let time = |what: &str, f: &dyn Fn() -> tch::Tensor| {
            let _ = f();
            let t: Vec<f64> = (0..reps)
                .map(|_| {
                    let t = Instant::now();
                    let _ = f();
                    t.elapsed().as_secs_f64() * 1e3
                })
                .collect();
            println!("  {what}: median {:.3} ms", median(t));
        };
        time("rfft [1, 32, 1000]", &|| {
            x.fft_rfft(Some(n), -1, "backward")
        });
        let block = || {
            let wr = weight.select(3, 0).permute([2, 0, 1]);
            let wi = weight.select(3, 1).permute([2, 0, 1]);
            tch::Tensor::cat(
                &[
                    tch::Tensor::cat(&[&wr, &wi], 2),
                    tch::Tensor::cat(&[-&wi, wr], 2),
                ],
                1,
            )
        };
        time(
            &format!("weight block [{m}, 64, 64] (built per call)"),
            &block,
        );
        let b = block();
        let xr = tch::Tensor::rand([m, 1, 2 * w], opts);
        time(&format!("bmm [{m}, 1, 64] x [{m}, 64, 64]"), &|| xr.bmm(&b));
        let spec = tch::Tensor::rand(
            [1, w, n / 2 + 1],
            (tch::Kind::ComplexFloat, tch::Device::Cpu),
        );
        time("irfft [1, 32, 501]", &|| {
            spec.fft_irfft(Some(n), -1, "backward")
        });
        let conv = tch::Tensor::rand([w, w, 1], opts);
        time("pointwise conv1d 32 -> 32", &|| {
            x.conv1d(&conv, None::<tch::Tensor>, [1], [0], [1], 1)
        });
        // The whole spectral convolution, prepared, on both of its paths, by batch: the time-major call
        // the FNO makes (the DFT as matmuls at 50 modes, rfft at 501) against the rfft path.
        let vs = tch::nn::VarStore::new(tch::Device::Cpu);
        let mut layer = SpectralConv1d::new(&vs.root(), w as usize, w as usize, m as usize)?;
        layer.prepare_inference(n, tch::Kind::Float);
        for batch in [1i64, 4, 16] {
            let h = tch::Tensor::rand([n, batch, w], opts);
            let hb = h.permute([1, 2, 0]).contiguous();
            time(
                &format!("spectral conv, prepared, time-major call, batch {batch}"),
                &|| layer.forward_inference_time_major(&h, tch::Kind::Float),
            );
            time(
                &format!("spectral conv, rfft path [b, c, n], batch {batch}"),
                &|| layer.forward(&hb),
            );
        }
    }
    println!(
        "loadavg {}",
        std::fs::read_to_string("/proc/loadavg")
            .unwrap_or_default()
            .trim()
    );
    Ok(())
}
