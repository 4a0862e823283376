//! Layer truths and the shape contract of every kind in both initial-condition forms.
use seakeep::dataset::Response;
use seakeep::operators::spectral_conv::SpectralConv1d;
use seakeep::operators::{build, preset, Inputs, KINDS};
use tch::{nn, Device, Kind, Tensor};

#[test]
fn spectral_convolution_with_all_modes_and_identity_weights_is_the_identity() {
    tch::set_num_threads(1);
    for n in [16i64, 17] {
        let vs = nn::VarStore::new(Device::Cpu);
        let c = 3i64;
        let modes = n / 2 + 1;
        let conv = SpectralConv1d::new(&vs.root(), c as usize, c as usize, modes as usize).unwrap();
        tch::no_grad(|| {
            let eye = Tensor::eye(c, (Kind::Float, Device::Cpu))
                .view([c, c, 1])
                .expand([c, c, modes], false);
            let w = Tensor::stack(
                &[
                    eye,
                    Tensor::zeros([c, c, modes], (Kind::Float, Device::Cpu)),
                ],
                3,
            );
            conv.weight().shallow_clone().copy_(&w);
        });
        let x = Tensor::randn([4, c, n], (Kind::Float, Device::Cpu));
        let y = conv.forward(&x);
        let err = (&y - &x).abs().max().double_value(&[]);
        assert!(err < 1e-5, "n={n}: identity error {err}");
        // Keeping fewer modes is a low-pass filter: a pure top-bin cosine disappears.
        let conv2 = SpectralConv1d::new(&(&vs.root() / "lp"), c as usize, c as usize, 2).unwrap();
        tch::no_grad(|| {
            let eye = Tensor::eye(c, (Kind::Float, Device::Cpu))
                .view([c, c, 1])
                .expand([c, c, 2], false);
            let w = Tensor::stack(
                &[eye, Tensor::zeros([c, c, 2], (Kind::Float, Device::Cpu))],
                3,
            );
            conv2.weight().shallow_clone().copy_(&w);
        });
        let t = Tensor::arange(n, (Kind::Float, Device::Cpu));
        let hi = (t * (2.0 * std::f64::consts::PI * 5.0 / n as f64))
            .cos()
            .view([1, 1, n])
            .expand([1, c, n], false);
        assert!(conv2.forward(&hi).abs().max().double_value(&[]) < 1e-5);
    }
}

#[test]
fn every_kind_maps_batch_by_nt_to_batch_by_nt_in_both_ic_forms() {
    tch::set_num_threads(1);
    let nt = 64;
    for kind in KINDS {
        for ic in [false, true] {
            let p = preset(kind, "small", Response::Heave, nt, ic).unwrap();
            let vs = nn::VarStore::new(Device::Cpu);
            let mut net = build(&p.spec, &vs.root()).unwrap();
            // Data-derived state (POD modes, band scales) from a random "training split".
            let train = Tensor::randn([20, nt as i64], (Kind::Float, Device::Cpu));
            net.fit_training_data(&train, &train.cumsum(1, Kind::Float))
                .unwrap();
            let eta = Tensor::randn([3, nt as i64], (Kind::Float, Device::Cpu));
            let c = Tensor::randn([3, 6], (Kind::Float, Device::Cpu));
            let k = net.prefix_len() as i64;
            let prefix = (k > 0).then(|| Tensor::zeros([3, k], (Kind::Float, Device::Cpu)));
            let inputs = Inputs {
                eta: &eta,
                ic: ic.then_some(&c),
                prefix: prefix.as_ref(),
            };
            let y = net.forward(&inputs, false);
            assert_eq!(y.size(), vec![3, nt as i64], "{kind} ic={ic}");
            let err = net.pointwise_error(&inputs, &eta, true);
            assert_eq!(err.dim(), 1, "{kind}");
            if ic {
                // The initial conditions must influence the output.
                let c2 = &c + 1.0;
                let inputs2 = Inputs {
                    eta: &eta,
                    ic: Some(&c2),
                    prefix: prefix.as_ref(),
                };
                let d = (net.forward(&inputs2, false) - &y)
                    .abs()
                    .max()
                    .double_value(&[]);
                assert!(d > 0.0, "{kind}: output ignores the initial conditions");
            }
        }
    }
}

/// The trainable parameters of `kind`'s paper preset for `response` (1,000 points), built on the CPU.
fn paper_parameter_count(kind: &str, response: Response) -> i64 {
    let p = preset(kind, "paper", response, 1000, false).unwrap();
    let vs = nn::VarStore::new(Device::Cpu);
    build(&p.spec, &vs.root()).unwrap();
    vs.trainable_variables()
        .iter()
        .map(|t| t.numel() as i64)
        .sum()
}

#[test]
fn paper_presets_build_at_full_size() {
    tch::set_num_threads(1);
    for kind in KINDS {
        for response in [Response::Heave, Response::Surge] {
            let p = preset(kind, "paper", response, 1000, false).unwrap();
            let vs = nn::VarStore::new(Device::Cpu);
            build(&p.spec, &vs.root()).unwrap_or_else(|e| panic!("{kind}: {e}"));
        }
    }
    // FNO width 32, 4 layers, modes 50: the reference's estimated ~418k parameters.
    let count = paper_parameter_count("fno", Response::Heave);
    let spectral = 4 * 32 * 32 * 50 * 2;
    let pointwise = 4 * (32 * 32 + 32);
    let rest = (2 * 32 + 32) + (32 * 128 + 128) + (128 + 1);
    assert_eq!(count, spectral + pointwise + rest);
    assert!(preset("fno", "paper-case11", Response::Heave, 1000, false).is_err());
    assert!(preset("transformer", "paper", Response::Heave, 1000, false).is_err());
}

#[test]
fn spec_json_is_tagged_by_kind_and_round_trips() {
    for kind in KINDS {
        let p = preset(kind, "paper", Response::Heave, 1000, true).unwrap();
        let json = serde_json::to_string(&p.spec).unwrap();
        assert!(json.contains(&format!("\"kind\":\"{kind}\"")), "{json}");
        let back = seakeep::operators::ModelSpec::from_json(&json).unwrap();
        assert_eq!(back, p.spec);
    }
    let e = seakeep::operators::ModelSpec::from_json(r#"{"kind":"fno","nt":10}"#).unwrap_err();
    assert!(e.to_string().contains("width"), "{e}");
}

#[test]
fn fno_domain_padding_keeps_the_record_length_and_changes_the_output() {
    tch::set_num_threads(1);
    let mut p = preset("fno", "small", Response::Heave, 50, false)
        .unwrap()
        .spec;
    let eta = Tensor::randn([2, 50], (Kind::Float, Device::Cpu));
    let inputs = Inputs {
        eta: &eta,
        ic: None,
        prefix: None,
    };
    tch::manual_seed(1);
    let vs = nn::VarStore::new(Device::Cpu);
    let plain = build(&p, &vs.root()).unwrap().forward(&inputs, false);
    if let seakeep::operators::ModelSpec::Fno(f) = &mut p {
        f.padding_fraction = 0.1;
    }
    tch::manual_seed(1);
    let vs = nn::VarStore::new(Device::Cpu);
    let padded = build(&p, &vs.root()).unwrap().forward(&inputs, false);
    assert_eq!(padded.size(), vec![2, 50]);
    assert!((&padded - &plain).abs().max().double_value(&[]) > 1e-6);
    if let seakeep::operators::ModelSpec::Fno(f) = &mut p {
        f.modes = 40;
    }
    let vs = nn::VarStore::new(Device::Cpu);
    let e = build(&p, &vs.root()).err().unwrap().to_string();
    assert!(
        e.contains("modes = 40") && e.contains("31 rfft bins of a padded record of 60 points"),
        "{e}"
    );
}

#[test]
fn spectral_convolution_matches_a_complex_einsum_reference() {
    tch::set_num_threads(1);
    let (b, i, o, n, m) = (3i64, 4i64, 5i64, 30i64, 7i64);
    let vs = nn::VarStore::new(Device::Cpu);
    let conv = SpectralConv1d::new(&vs.root(), i as usize, o as usize, m as usize).unwrap();
    tch::no_grad(|| {
        let w = Tensor::randn([i, o, m, 2], (Kind::Float, Device::Cpu));
        conv.weight().shallow_clone().copy_(&w);
    });
    let x = Tensor::randn([b, i, n], (Kind::Float, Device::Cpu));
    let x_ft = x.fft_rfft(Some(n), -1, "backward").narrow(2, 0, m);
    let w = conv.weight().detach().view_as_complex();
    let mixed = Tensor::einsum("bix,iox->box", &[x_ft, w], None::<i64>);
    let pad = Tensor::zeros([b, o, n / 2 + 1 - m], (Kind::ComplexFloat, Device::Cpu));
    let reference = Tensor::cat(&[mixed, pad], 2).fft_irfft(Some(n), -1, "backward");
    let err = (conv.forward(&x) - reference).abs().max().double_value(&[]);
    assert!(
        err < 1e-4,
        "spectral convolution differs from the complex einsum by {err}"
    );
}

#[test]
fn sa_wno_paper_preset_is_the_authors_network() {
    // The SA-WNO code: 5 blocks, width 48, db24 level 6, weights on the approximation (61) and the
    // three coarsest details (61, 76, 106); the reference estimates ~3.52M parameters.
    let count = paper_parameter_count("sa-wno", Response::Surge);
    let (w, blocks) = (48, 5);
    let wavelet = blocks * w * w * (61 + 61 + 76 + 106);
    let pointwise = blocks * (w * w + w);
    let rest = (2 * w + w) + (w * 128 + 128) + (128 + 1);
    assert_eq!(count, wavelet + pointwise + rest);
    assert!((3.50e6..3.55e6).contains(&(count as f64)), "{count}");
    // The paper's plain WNO keeps one learned detail band.
    let p = preset("wno", "paper", Response::Surge, 1000, false).unwrap();
    match p.spec {
        seakeep::operators::ModelSpec::Wno(s) => assert_eq!(s.learned_details, 1),
        other => panic!("{other:?}"),
    }
}

#[test]
fn preset_budgets_and_losses_follow_the_papers_codes() {
    use seakeep::operators::{Budget, Loss};
    // GRU tables count passes over the training set.
    for (case, epochs) in [(1, 3000), (2, 3000), (3, 1000)] {
        let p = preset(
            "gru",
            &format!("paper-case{case}"),
            Response::Heave,
            1000,
            false,
        )
        .unwrap();
        assert_eq!(p.options.budget, Budget::Epochs(epochs), "case {case}");
    }
    // The reference FNO and WNO codes train on relative L2; SA-WNO's on the weighted MSE.
    for (kind, loss) in [
        ("fno", Loss::RelL2),
        ("wno", Loss::RelL2),
        ("sa-wno", Loss::Mse),
        ("deeponet", Loss::Mse),
        ("gru", Loss::Mse),
    ] {
        let p = preset(kind, "paper", Response::Heave, 1000, false).unwrap();
        assert_eq!(p.options.loss, loss, "{kind}");
    }
}
