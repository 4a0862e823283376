//! The prepared inference form (`TrainedModel::prepare_for_inference`, what the server does to every
//! checkpoint it loads) against the unprepared forward pass of the same variables: FNO on both paths of
//! the spectral convolution (the truncated DFT as matmuls at 50 modes, rfft/irfft at the surge preset's
//! 501), with domain padding, with varying initial conditions, one record and a batch, f32 and bf16; the
//! DeepONet kinds, whose prepared form is their trunk evaluated once on the time grid. And the contract
//! that makes it safe: training's forward pass never reads the prepared form.
mod common;

use common::ops::padded_small_fno;
use seakeep::dataset::Response;
use seakeep::operators::normalizer::ChannelStats;
use seakeep::operators::spectral_conv::SpectralConv1d;
use seakeep::operators::{predict, preset, Normalizer, Precision, TrainedModel};
use tch::{nn, Device, Kind, Tensor};

fn normalizer() -> Normalizer {
    let stats = |n: usize, mean: f64, std: f64| ChannelStats {
        mean: vec![mean; n],
        std: vec![std; n],
    };
    Normalizer {
        eta: stats(1, 0.1, 1.7),
        response: stats(1, -0.4, 2.5),
        ic: stats(6, 0.05, 0.8),
    }
}

/// Relative L2 difference and the largest absolute difference of `a` from `b`.
fn differ(a: &[f32], b: &[f32]) -> (f64, f64) {
    assert_eq!(a.len(), b.len());
    let (mut num, mut den, mut worst) = (0.0f64, 0.0f64, 0.0f64);
    for (x, y) in a.iter().zip(b) {
        let d = (*x as f64 - *y as f64).abs();
        num += d * d;
        den += (*y as f64).powi(2);
        worst = worst.max(d);
    }
    ((num / den).sqrt(), worst)
}

fn record(n: usize, nt: usize, seed: f32) -> Vec<f32> {
    (0..n * nt)
        .map(|i| 1.3 * ((i as f32) * 0.11 + seed).sin() + 0.4 * ((i as f32) * 0.023).cos())
        .collect()
}

#[test]
fn prepared_fno_predicts_what_the_unprepared_one_does() {
    tch::set_num_threads(1);
    let spec = |response, nt, ic| preset("fno", "paper", response, nt, ic).unwrap().spec;
    let padded = padded_small_fno();
    let cases = [
        (
            "paper heave, 50 modes (DFT path)",
            spec(Response::Heave, 1000, false),
        ),
        (
            "paper surge, 501 modes (rfft path)",
            spec(Response::Surge, 1000, false),
        ),
        (
            "paper pitch, varying ICs",
            spec(Response::Pitch, 1000, true),
        ),
        ("small, padded, 6 modes (DFT path)", padded),
    ];
    for (what, spec) in cases {
        tch::manual_seed(17);
        let mut model =
            TrainedModel::new(&spec, Response::Heave, normalizer(), String::new()).unwrap();
        let nt = spec.io().nt;
        for n in [1usize, 5, 40] {
            let eta = record(n, nt, n as f32);
            let ic_values: Vec<f32> = (0..n * 6).map(|i| 0.2 * (i as f32 * 0.7).sin()).collect();
            let ic = spec.io().initial_conditions.then_some(&ic_values[..]);
            for precision in [Precision::F32, Precision::Bf16] {
                let mut model_unprepared =
                    TrainedModel::new(&spec, Response::Heave, normalizer(), String::new()).unwrap();
                copy_weights(&model, &mut model_unprepared);
                model_unprepared.set_precision(precision);
                let want = predict(&model_unprepared, &eta, n, ic).unwrap();
                model.set_precision(precision);
                model.prepare_for_inference();
                assert!(model.is_prepared());
                let got = predict(&model, &eta, n, ic).unwrap();
                let (rel, worst) = differ(&got, &want);
                // The same products on the same operands: equal to f32 rounding (in fact bit for bit).
                assert!(
                    rel < 1e-6,
                    "{what}, {n} records, {precision:?}: prepared differs by relative L2 {rel:e} (max {worst:e})"
                );
                // And the prediction is not trivially equal: the network does depend on its weights.
                let spread = want.iter().fold(0.0f32, |m, v| m.max((v - want[0]).abs()));
                assert!(
                    spread > 1e-4,
                    "{what}: a constant prediction proves nothing"
                );
            }
        }
    }
}

#[test]
fn prepared_deeponets_predict_what_the_unprepared_ones_do() {
    tch::set_num_threads(1);
    let cases = [
        ("deeponet", "paper", Response::Heave, false),
        ("deeponet", "paper", Response::Surge, false),
        ("sa-deeponet", "paper", Response::Heave, false),
        ("w-deeponet", "paper", Response::Heave, false),
        ("w-deeponet", "paper-case7", Response::Pitch, true),
    ];
    for (kind, name, response, with_ic) in cases {
        let spec = preset(kind, name, response, 1000, with_ic).unwrap().spec;
        tch::manual_seed(23);
        let mut model = TrainedModel::new(&spec, response, normalizer(), String::new()).unwrap();
        let mut unprepared =
            TrainedModel::new(&spec, response, normalizer(), String::new()).unwrap();
        copy_weights(&model, &mut unprepared);
        model.prepare_for_inference();
        assert!(model.is_prepared());
        for n in [1usize, 7] {
            let eta = record(n, 1000, n as f32);
            let ic_values: Vec<f32> = (0..n * 6).map(|i| 0.3 * (i as f32 * 0.9).cos()).collect();
            let ic = with_ic.then_some(&ic_values[..]);
            let want = predict(&unprepared, &eta, n, ic).unwrap();
            let got = predict(&model, &eta, n, ic).unwrap();
            let (rel, worst) = differ(&got, &want);
            // The trunk evaluated once on the same grid: the same products, equal to f32 rounding.
            assert!(
                rel < 1e-6,
                "{kind} {name} {response:?}, {n} records: the prepared trunk differs by relative L2 {rel:e} (max {worst:e})"
            );
            let spread = want.iter().fold(0.0f32, |m, v| m.max((v - want[0]).abs()));
            assert!(
                spread > 1e-6,
                "{kind}: a constant prediction proves nothing"
            );
        }
    }
}

/// Copies every variable of `from` into `to` (same spec).
fn copy_weights(from: &TrainedModel, to: &mut TrainedModel) {
    let src = from.var_store().variables();
    tch::no_grad(|| {
        for (name, mut var) in to.var_store().variables() {
            var.copy_(&src[&name]);
        }
    });
}

#[test]
fn training_never_reads_the_prepared_form() {
    tch::set_num_threads(1);
    tch::manual_seed(4);
    for (n, m) in [(1000i64, 50i64), (1000, 501)] {
        let vs = nn::VarStore::new(Device::Cpu);
        let mut conv = SpectralConv1d::new(&vs.root(), 4, 4, m as usize).unwrap();
        let h = Tensor::randn([n, 2, 4], (Kind::Float, Device::Cpu));
        conv.prepare_inference(n, Kind::Float);
        let before = tch::no_grad(|| conv.forward_inference_time_major(&h, Kind::Float));
        // An optimiser step changes the weights in place...
        tch::no_grad(|| {
            let _ = conv.weight().shallow_clone().g_mul_scalar_(2.0);
        });
        // ...and the training path sees it (the map is linear in the weights) and gets gradients,
        let trained = conv.forward_time_major(&h, Kind::Float);
        let e =
            (&trained - &before * 2.0).norm().double_value(&[]) / before.norm().double_value(&[]);
        assert!(
            e < 1e-5,
            "modes {m}: training path did not see the new weights ({e})"
        );
        trained.square().sum(Kind::Float).backward();
        let g = conv
            .weight()
            .grad()
            .abs()
            .sum(Kind::Float)
            .double_value(&[]);
        assert!(g > 0.0, "modes {m}: no gradient through the training path");
        // while the prepared form is what was built (served models' weights never change).
        let served = tch::no_grad(|| conv.forward_inference_time_major(&h, Kind::Float));
        assert_eq!(served, before, "modes {m}: the prepared form changed");
        // Preparing again takes the new weights.
        conv.prepare_inference(n, Kind::Float);
        let again = tch::no_grad(|| conv.forward_inference_time_major(&h, Kind::Float));
        let e = (&again - &trained.detach()).norm().double_value(&[])
            / trained.norm().double_value(&[]);
        assert!(e < 1e-6, "modes {m}: re-prepared form differs by {e}");
    }
}

/// A prediction of many records on two threads splits them into two blocks, each on a thread of its own
/// with one libtorch thread (`operators::parallel`, the default): every record's prediction equals the
/// one-thread pass, its initial conditions and response prefix going with it. 37 records: blocks of 18
/// and 19, each more than one FNO pass of 16.
#[test]
fn records_split_across_threads_predict_what_one_thread_does() {
    assert!(seakeep::operators::split_records(), "the default");
    let (n, nt) = (37usize, 200usize);
    let cases = [
        ("fno, varying initial conditions", "fno", true),
        (
            "deeponet-history, response prefixes",
            "deeponet-history",
            false,
        ),
        ("gru", "gru", false),
    ];
    for (label, kind, with_ic) in cases {
        let spec = preset(kind, "paper", Response::Heave, nt, with_ic)
            .unwrap()
            .spec;
        let mut model =
            TrainedModel::new(&spec, Response::Heave, normalizer(), String::new()).unwrap();
        model.prepare_for_inference();
        let eta = Tensor::from_slice(&record(n, nt, 0.3)).view([n as i64, nt as i64]);
        // Per-record values, so that a block paired with another block's rows would show.
        let ic = with_ic.then(|| {
            Tensor::arange(n as i64 * 6, (Kind::Float, Device::Cpu)).view([n as i64, 6]) * 0.01
        });
        let k = model.prefix_len() as i64;
        let prefix = (k > 0).then(|| {
            Tensor::arange(n as i64 * k, (Kind::Float, Device::Cpu)).view([n as i64, k]) * 0.02
        });
        let run = |threads: i32| {
            tch::set_num_threads(threads);
            let out = model
                .predict_tensor(&eta, ic.as_ref(), prefix.as_ref())
                .unwrap();
            assert_eq!(out.size(), [n as i64, nt as i64], "{label}");
            Vec::<f32>::try_from(out.flatten(0, -1)).unwrap()
        };
        let one = run(1);
        let two = run(2);
        assert_eq!(
            tch::get_num_threads(),
            2,
            "{label}: the caller's thread count is kept"
        );
        let (rel, worst) = differ(&two, &one);
        assert!(
            rel < 1e-5,
            "{label}: relative difference {rel:e} (largest {worst:e})"
        );
        // The records differ from each other, so the comparison above has something to catch.
        let (first, second) = (&one[..nt], &one[nt..2 * nt]);
        assert!(
            differ(first, second).0 > 1e-3,
            "{label}: records should differ"
        );
    }
}
