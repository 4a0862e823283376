//! libtorch links and runs: a tensor op and one Adam step, each against its closed form.
use tch::nn::{self, OptimizerConfig};
use tch::{Device, Kind, Tensor};

#[test]
fn tensor_op_matches_closed_form() {
    // sum_{k=1}^{n} k^2 = n(n+1)(2n+1)/6
    let n = 100i64;
    let k = Tensor::arange_start(1, n + 1, (Kind::Double, Device::Cpu));
    let s = f64::try_from((&k * &k).sum(Kind::Double)).unwrap();
    assert_eq!(s, (n * (n + 1) * (2 * n + 1) / 6) as f64);
}

#[test]
fn one_adam_step_moves_by_the_learning_rate() {
    // Adam's first step is lr * m_hat / (sqrt(v_hat) + eps) = lr * g / (|g| + eps): a move of lr
    // against the gradient's sign, whatever the gradient's size.
    let vs = nn::VarStore::new(Device::Cpu);
    let w = vs.root().f_var("w", &[3], nn::Init::Const(0.0)).unwrap();
    let lr = 0.1;
    let mut opt = nn::Adam::default().build(&vs, lr).unwrap();
    let target = Tensor::from_slice(&[3.0f32, -2.0, 0.5]);
    let loss = (&w - &target).square().sum(Kind::Float);
    opt.backward_step(&loss);
    let got: Vec<f32> = Vec::<f32>::try_from(&w.detach()).unwrap();
    for (g, t) in got.iter().zip([3.0f32, -2.0, 0.5]) {
        assert!((g - (lr as f32) * t.signum()).abs() < 1e-6, "w = {got:?}");
    }
}
