//! The FNO's fast paths against references: the time-major spectral convolution (truncated DFT as two
//! matrix products) against an rfft + complex einsum + irfft written here, the whole time-major FNO
//! against the reference layout `[batch, channels, time]` built from the same variables, and bf16
//! predictions of a trained paper FNO against its f32 predictions (relative L2 error within 2 % of itself),
//! and bf16 training against f32 training of the same FNO.
mod common;

use std::sync::atomic::AtomicBool;

use common::ops::padded_small_fno;
use seakeep::dataset::Response;
use seakeep::operators::spectral_conv::SpectralConv1d;
use seakeep::operators::synthetic::{driven_oscillator, OscillatorConfig};
use seakeep::operators::{
    activate, build, predict, preset, train, Budget, Inputs, ModelSpec, Precision,
};
use tch::{nn, Device, Kind, Tensor};

const CPU: (Kind, Device) = (Kind::Float, Device::Cpu);

/// `n` driven-oscillator records of `nt` points (0.2 s steps, 0.6 rad/s), drawn from `seed`.
fn oscillator(n: usize, nt: usize, seed: u64) -> seakeep::dataset::Dataset {
    driven_oscillator(&OscillatorConfig {
        records: n,
        nt,
        dt_s: 0.2,
        omega_rad_s: 0.6,
        seed,
        ..Default::default()
    })
}

fn rel(a: &Tensor, b: &Tensor) -> f64 {
    (a - b).norm().double_value(&[]) / b.norm().double_value(&[])
}

/// The original FNO's spectral convolution: rfft, einsum("bix,iox->box") on the lowest `modes` bins,
/// zeros above, irfft. `x`: `[batch, in, n]`; `w`: `[in, out, modes, 2]`.
fn spectral_reference(x: &Tensor, w: &Tensor) -> Tensor {
    let (b, _, n) = x.size3().unwrap();
    let (o, m) = (w.size()[1], w.size()[2]);
    let x_ft = x.fft_rfft(Some(n), -1, "backward").narrow(2, 0, m);
    let mixed = Tensor::einsum(
        "bix,iox->box",
        &[x_ft, w.contiguous().view_as_complex()],
        None::<i64>,
    );
    let out = Tensor::zeros([b, o, n / 2 + 1], (Kind::ComplexFloat, Device::Cpu));
    out.narrow(2, 0, m).copy_(&mixed);
    out.fft_irfft(Some(n), -1, "backward")
}

#[test]
fn time_major_spectral_convolution_matches_rfft_and_einsum() {
    tch::set_num_threads(1);
    tch::manual_seed(3);
    // (n, modes): the paper FNO (DFT path), short even and odd records (DFT path, DC bin included),
    // and all 501 bins of the surge preset (the rfft fallback).
    for (n, m) in [(1000i64, 50i64), (24, 2), (37, 3), (1000, 501), (64, 20)] {
        let (b, i, o) = (3i64, 4i64, 5i64);
        let vs = nn::VarStore::new(Device::Cpu);
        let conv = SpectralConv1d::new(&vs.root(), i as usize, o as usize, m as usize).unwrap();
        let x = Tensor::randn([b, i, n], CPU);
        let want = spectral_reference(&x, conv.weight());
        // Twice: the second call reuses the bases built by the first.
        for _ in 0..2 {
            let got = conv
                .forward_time_major(&x.permute([2, 0, 1]).contiguous(), Kind::Float)
                .permute([1, 2, 0]);
            assert_eq!(got.size(), vec![b, o, n]);
            let e = rel(&got, &want);
            assert!(e < 2e-6, "n={n} modes={m}: relative L2 difference {e}");
        }
        // The reference-layout forward agrees too.
        let e = rel(&conv.forward(&x), &want);
        assert!(e < 2e-6, "n={n} modes={m}: forward differs by {e}");
        // Gradients flow through the DFT path (the trainer uses it).
        let y = conv.forward_time_major(&x.permute([2, 0, 1]).contiguous(), Kind::Float);
        y.square().sum(Kind::Float).backward();
        assert!(
            conv.weight()
                .grad()
                .abs()
                .sum(Kind::Float)
                .double_value(&[])
                > 0.0
        );
    }
}

/// The FNO in the reference layout `[batch, channels, time]` from the variables of `vs`.
fn fno_reference(vs: &nn::VarStore, spec: &ModelSpec, eta: &Tensor) -> Tensor {
    let ModelSpec::Fno(s) = spec else {
        unreachable!()
    };
    let v = vs.variables();
    let (b, nt) = eta.size2().unwrap();
    let pad = (s.padding_fraction * nt as f64).round() as i64;
    let grid = Tensor::linspace(0.0, 1.0, nt, CPU)
        .view([1, 1, nt])
        .expand([b, 1, nt], false);
    let x = Tensor::cat(&[eta.unsqueeze(1), grid], 1);
    let mut h = x
        .permute([0, 2, 1])
        .linear(&v["lift.weight"], Some(&v["lift.bias"]))
        .permute([0, 2, 1]);
    h = h.constant_pad_nd([pad, pad]);
    for l in 0..s.layers {
        let k = spectral_reference(&h, &v[&format!("spectral{l}.weight")]);
        let w = h.conv1d(
            &v[&format!("pointwise{l}.weight")],
            Some(&v[&format!("pointwise{l}.bias")]),
            [1],
            [0],
            [1],
            1,
        );
        h = k + w;
        if l + 1 < s.layers {
            h = activate(&h, s.activation);
        }
    }
    let h = h.narrow(2, pad, nt).permute([0, 2, 1]);
    let h = activate(
        &h.linear(&v["head.weight"], Some(&v["head.bias"])),
        s.activation,
    );
    h.linear(&v["out.weight"], Some(&v["out.bias"]))
        .squeeze_dim(2)
}

#[test]
fn time_major_fno_matches_the_reference_layout() {
    tch::set_num_threads(1);
    let paper = preset("fno", "paper", Response::Heave, 1000, false)
        .unwrap()
        .spec;
    let padded = padded_small_fno();
    let surge = preset("fno", "paper", Response::Surge, 1000, false)
        .unwrap()
        .spec;
    for (what, spec) in [("paper", &paper), ("padded", &padded), ("surge", &surge)] {
        tch::manual_seed(5);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = build(spec, &vs.root()).unwrap();
        let nt = spec.io().nt as i64;
        let eta = Tensor::randn([4, nt], CPU);
        let inputs = Inputs {
            eta: &eta,
            ic: None,
            prefix: None,
        };
        let want = tch::no_grad(|| fno_reference(&vs, spec, &eta));
        let got = tch::no_grad(|| net.forward(&inputs, false));
        let e = rel(&got, &want);
        assert!(e < 1e-5, "{what}: relative L2 difference {e}");
        let got = tch::no_grad(|| net.forward_inference(&inputs, Precision::F32));
        assert!(rel(&got, &want) < 1e-5, "{what}: forward_inference");
    }
}

#[test]
fn bf16_predictions_of_a_trained_paper_fno_keep_its_accuracy() {
    tch::set_num_threads(1);
    tch::manual_seed(11);
    let nt = 1000;
    let records = |n, seed| oscillator(n, nt, seed);
    let p = preset("fno", "paper", Response::Heave, nt, false).unwrap();
    let mut o = p.options.clone();
    o.budget = Budget::Epochs(15);
    let ds = records(200, 21);
    let mut out = train(
        &ds,
        Response::Heave,
        &p.spec,
        &o,
        &mut |_| {},
        &AtomicBool::new(false),
    )
    .unwrap();
    let test = records(100, 22);
    let truth = Tensor::from_slice(&test.responses[&Response::Heave]).view([100, nt as i64]);
    let mut rel_l2 = |precision| {
        out.model.set_precision(precision);
        let y = predict(&out.model, &test.eta, 100, None).unwrap();
        let y = Tensor::from_slice(&y).view([100, nt as i64]);
        let m = seakeep::operators::metrics::evaluate(&y, &truth);
        (m.rel_l2, y)
    };
    let (f32_l2, y32) = rel_l2(Precision::F32);
    let (bf16_l2, y16) = rel_l2(Precision::Bf16);
    let change = (bf16_l2 - f32_l2).abs() / f32_l2;
    println!(
        "trained paper FNO: relative L2 {f32_l2:.5} (f32), {bf16_l2:.5} (bf16), change {:.3} % of itself; \
         bf16 vs f32 predictions differ by {:.4} relative L2",
        100.0 * change,
        rel(&y16, &y32)
    );
    // Trained: far better than predicting zero (relative L2 1); and bf16 really ran (it rounds).
    assert!(
        f32_l2 < 0.5,
        "the model did not train: relative L2 {f32_l2}"
    );
    assert!(rel(&y16, &y32) > 1e-5, "bf16 predictions equal f32's");
    // Measured: 0.0813 -> 0.0825 (1.45 % of itself, predictions 0.64 % apart), and on another machine
    // 0.0828 -> 0.0802 (3.2 %, predictions 0.95 % apart): the 15-epoch training is not bit-reproducible
    // across machines (oneDNN picks its kernels by CPU) or runs (other tests in this binary set libtorch's
    // thread count), and bf16's rounding moves a metric this small by a few % either way. That misses the
    // 1 % bar of issue #15 on this narrow-band synthetic oscillator (the same network trained in PyTorch on
    // `seakeep simulate` heave records moved by 0.1 %), which is why bf16 is opt-in. The bounds here catch
    // a bf16 path that goes wrong: a wrong cast or a lost bias moves the predictions by far more than 2 %.
    assert!(
        rel(&y16, &y32) < 0.02,
        "bf16 predictions differ from f32's by {:.4} relative L2",
        rel(&y16, &y32)
    );
    assert!(
        change < 0.06,
        "bf16 changes relative L2 by {:.3} %",
        100.0 * change
    );
}

/// bf16 training (`TrainOptions::precision`): the same network, seed and records trained in f32 and in
/// bf16 mixed precision, for each kind with a bf16 path. The bf16 steps really ran in bf16 (the first
/// epoch's training loss differs from f32's), the gradients reached the f32 weights (the model learnt),
/// and it learnt about as well: its f32 test error within 1.5 times the f32-trained model's (measured
/// on an AMD EPYC Zen 5, test relative L2 f32 / bf16: fno 0.0465 / 0.0491, deeponet 0.2428 / 0.2506,
/// pod-deeponet 0.1935 / 0.1757). Kinds without a bf16 path refuse, naming the kinds that have one.
#[test]
fn bf16_training_learns_as_f32_training_does() {
    tch::set_num_threads(1);
    let nt = 200;
    let records = |n, seed| oscillator(n, nt, seed);
    let ds = records(240, 31);
    let test = records(60, 32);
    let truth = Tensor::from_slice(&test.responses[&Response::Heave]).view([60, nt as i64]);
    for kind in ["fno", "deeponet", "pod-deeponet"] {
        let p = preset(kind, "small", Response::Heave, nt, false).unwrap();
        let run = |precision| {
            let mut o = p.options.clone();
            o.budget = Budget::Epochs(30);
            o.precision = precision;
            let out = train(
                &ds,
                Response::Heave,
                &p.spec,
                &o,
                &mut |_| {},
                &AtomicBool::new(false),
            )
            .unwrap();
            let y = predict(&out.model, &test.eta, 60, None).unwrap();
            let y = Tensor::from_slice(&y).view([60, nt as i64]);
            let first = out.history[0].train_loss;
            (
                seakeep::operators::metrics::evaluate(&y, &truth).rel_l2,
                first,
            )
        };
        let (f32_l2, f32_first) = run(Precision::F32);
        let (bf16_l2, bf16_first) = run(Precision::Bf16);
        println!(
            "small {kind}, 30 epochs: test relative L2 {f32_l2:.4} trained in f32, {bf16_l2:.4} in bf16; \
             first epoch's training loss {f32_first:.6} / {bf16_first:.6}"
        );
        assert!(
            f32_l2 < 0.5,
            "{kind}: the f32 model did not train: {f32_l2}"
        );
        assert_ne!(
            f32_first, bf16_first,
            "{kind}: bf16 training computed what f32 did: the precision was not applied"
        );
        assert!(
            bf16_l2 < 1.5 * f32_l2,
            "{kind}: bf16 training: relative L2 {bf16_l2} against f32's {f32_l2}"
        );
    }

    let gru = preset("gru", "small", Response::Heave, nt, false).unwrap();
    let mut o = gru.options.clone();
    o.budget = Budget::Epochs(1);
    o.precision = Precision::Bf16;
    let err = train(
        &ds,
        Response::Heave,
        &gru.spec,
        &o,
        &mut |_| {},
        &AtomicBool::new(false),
    )
    .unwrap_err()
    .to_string();
    assert!(
        err.contains("gru trains in f32 only") && err.contains("bf16 training is for fno"),
        "{err}"
    );
}
