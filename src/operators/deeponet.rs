//! The DeepONet family: branch/trunk MLPs with a dot-product merge (vanilla and the self-adaptive kind,
//! whose point weights live in the trainer), POD-DeepONet and DeepONet with history. The varying-IC form
//! adds a second branch on the 6 initial conditions, merged with the first by a Hadamard product.
use tch::{nn, Kind, Tensor};

use super::spec::{Activation, DeepOnetSpec, HistoryDeepOnetSpec, PodDeepOnetSpec};
use super::{activate, Inputs, NeuralOperator, OperatorError, Precision, Result};

/// Fully connected net with Glorot-normal weights and zero biases (the paper's code), activation on every
/// layer but the last unless `last_activation`.
pub struct Mlp {
    layers: Vec<nn::Linear>,
    activation: Activation,
    last_activation: bool,
}

impl Mlp {
    /// `sizes`: input width then every layer's width, e.g. `[1000, 100, 100, 100]`.
    pub fn new(
        root: &nn::Path,
        sizes: &[usize],
        activation: Activation,
        last_activation: bool,
    ) -> Mlp {
        let layers = sizes
            .windows(2)
            .enumerate()
            .map(|(i, w)| {
                let (fan_in, fan_out) = (w[0] as i64, w[1] as i64);
                let std = (2.0 / (fan_in + fan_out) as f64).sqrt();
                let cfg = nn::LinearConfig {
                    ws_init: nn::Init::Randn {
                        mean: 0.0,
                        stdev: std,
                    },
                    bs_init: Some(nn::Init::Const(0.0)),
                    bias: true,
                };
                nn::linear(root / format!("{i}"), fan_in, fan_out, cfg)
            })
            .collect();
        Mlp {
            layers,
            activation,
            last_activation,
        }
    }

    /// `[..., in]` -> `[..., out]`.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        self.forward_in(x, Kind::Float)
    }

    /// `forward` with the products and activations in `kind` (Float: `forward` itself, no copy; or
    /// BFloat16 for a mixed-precision training step: the f32 weights are cast, so their gradients
    /// come back in f32), the result in `kind`.
    pub fn forward_in(&self, x: &Tensor, kind: Kind) -> Tensor {
        let n = self.layers.len();
        let mut h = x.to_kind(kind);
        for (i, layer) in self.layers.iter().enumerate() {
            h = h.linear(
                &layer.ws.to_kind(kind),
                layer.bs.as_ref().map(|b| b.to_kind(kind)),
            );
            if i + 1 < n || self.last_activation {
                h = activate(&h, self.activation);
            }
        }
        h
    }
}

/// The trunk of a DeepONet-form net: `inputs` values in (the time, and for the history kind the past
/// responses), then `net.trunk`'s widths.
pub fn trunk(root: &nn::Path, inputs: usize, net: &DeepOnetSpec) -> Mlp {
    let sizes: Vec<usize> = std::iter::once(inputs)
        .chain(net.trunk.iter().copied())
        .collect();
    Mlp::new(
        &(root / "trunk"),
        &sizes,
        net.activation,
        net.trunk_last_activation,
    )
}

/// A trunk whose input is fixed (the time grid, or for W-DeepONet its approximation band): its output
/// is the same for every record, so a served model evaluates it once (`prepare`).
pub struct GridTrunk {
    net: Mlp,
    grid: Tensor,
    /// The output on the grid, kept by `prepare`.
    served: Option<Tensor>,
}

impl GridTrunk {
    /// `net` on the points `grid` (`[points, 1]`).
    pub fn new(net: Mlp, grid: Tensor) -> GridTrunk {
        GridTrunk {
            net,
            grid,
            served: None,
        }
    }

    /// `[points, q]`, through the network (what training differentiates).
    pub fn output(&self) -> Tensor {
        self.net.forward(&self.grid)
    }

    /// `output` with the network's products in `kind` (`Mlp::forward_in`).
    pub fn output_in(&self, kind: Kind) -> Tensor {
        self.net.forward_in(&self.grid, kind)
    }

    /// `output` as `prepare` kept it; evaluated afresh before `prepare` has run.
    pub fn served_output(&self) -> Tensor {
        self.served
            .as_ref()
            .map_or_else(|| self.output(), Tensor::shallow_clone)
    }

    /// Evaluates the output once, for a model whose weights no longer change
    /// (`NeuralOperator::prepare_inference`).
    pub fn prepare(&mut self) {
        self.served = Some(tch::no_grad(|| self.output()));
    }
}

fn latent(widths: &[usize], what: &str) -> Result<usize> {
    match widths.last() {
        Some(&q) if q > 0 && widths.iter().all(|&w| w > 0) => Ok(q),
        _ => Err(OperatorError::InvalidSpec(format!(
            "{what} needs at least one layer width, all positive (got {widths:?})"
        ))),
    }
}

/// The branch side: the wave-record branch and, in the varying-IC form, the IC branch. `[batch, q]`.
pub struct Branches {
    eta: Mlp,
    ic: Option<Mlp>,
}

impl Branches {
    /// The branches of a DeepONet-form net (`net`: vanilla, the history kind's and W-DeepONet's) whose
    /// record branch takes `input` values.
    pub fn of(root: &nn::Path, input: usize, net: &DeepOnetSpec) -> Result<Branches> {
        Branches::new(
            root,
            input,
            &net.branch,
            &net.ic_branch,
            net.io.initial_conditions,
            net.activation,
        )
    }

    /// `ic_hidden`: hidden widths of the IC branch (empty: reuse the record branch's hidden widths).
    pub fn new(
        root: &nn::Path,
        input: usize,
        widths: &[usize],
        ic_hidden: &[usize],
        with_ic: bool,
        activation: Activation,
    ) -> Result<Branches> {
        let q = latent(widths, "the branch net")?;
        let sizes: Vec<usize> = std::iter::once(input)
            .chain(widths.iter().copied())
            .collect();
        let eta = Mlp::new(&(root / "branch"), &sizes, activation, false);
        let ic = with_ic.then(|| {
            let hidden = if ic_hidden.is_empty() {
                &widths[..widths.len() - 1]
            } else {
                ic_hidden
            };
            let sizes: Vec<usize> = std::iter::once(6)
                .chain(hidden.iter().copied())
                .chain([q])
                .collect();
            Mlp::new(&(root / "ic_branch"), &sizes, activation, false)
        });
        Ok(Branches { eta, ic })
    }

    pub fn forward(&self, eta: &Tensor, ic: Option<&Tensor>) -> Tensor {
        self.forward_in(eta, ic, Kind::Float)
    }

    /// `forward` with the products in `kind` (`Mlp::forward_in`), the result in `kind`.
    pub fn forward_in(&self, eta: &Tensor, ic: Option<&Tensor>, kind: Kind) -> Tensor {
        let b = self.eta.forward_in(eta, kind);
        match (&self.ic, ic) {
            (Some(net), Some(ic)) => b * net.forward_in(ic, kind),
            _ => b,
        }
    }
}

fn check_match(branch: &[usize], trunk: &[usize]) -> Result<usize> {
    let q = latent(branch, "the branch net")?;
    let qt = latent(trunk, "the trunk net")?;
    if q != qt {
        return Err(OperatorError::InvalidSpec(format!(
            "branch and trunk must end in the same latent width q, got {q} and {qt}"
        )));
    }
    Ok(q)
}

/// Vanilla DeepONet: `G(eta)(t) = sum_k b_k(eta) tau_k(t) + b0`, evaluated on the whole grid at once
/// (Cartesian-product form), `t` scaled to [0, 1].
pub struct DeepOnet {
    branches: Branches,
    trunk: GridTrunk,
    bias: Tensor,
    /// The training steps' arithmetic (`set_training_precision`).
    train_kind: Kind,
}

impl DeepOnet {
    pub fn new(root: &nn::Path, spec: &DeepOnetSpec) -> Result<DeepOnet> {
        check_match(&spec.branch, &spec.trunk)?;
        let nt = spec.io.nt;
        let branches = Branches::of(root, nt, spec)?;
        let trunk = trunk(root, 1, spec);
        let bias = root.zeros("bias", &[1]);
        let grid = Tensor::linspace(0.0, spec.time_span, nt as i64, (Kind::Float, root.device()))
            .view([-1, 1]);
        Ok(DeepOnet {
            branches,
            trunk: GridTrunk::new(trunk, grid),
            bias,
            train_kind: Kind::Float,
        })
    }

    /// The branch of every record against the trunk's output on the grid, `trunk_out` `[nt, q]` (in
    /// `kind`), the products in `kind`, the result f32.
    fn merge(&self, inputs: &Inputs, trunk_out: &Tensor, kind: Kind) -> Tensor {
        let b = self.branches.forward_in(inputs.eta, inputs.ic, kind);
        b.matmul(&trunk_out.tr()).to_kind(Kind::Float) + &self.bias
    }
}

impl NeuralOperator for DeepOnet {
    /// A training step in the training precision (branch, trunk and merge), every other pass in f32.
    fn forward(&self, inputs: &Inputs, train: bool) -> Tensor {
        let kind = if train { self.train_kind } else { Kind::Float };
        self.merge(inputs, &self.trunk.output_in(kind), kind)
    }

    fn set_training_precision(&mut self, precision: Precision) -> Result<()> {
        self.train_kind = precision.kind();
        Ok(())
    }

    fn forward_inference(&self, inputs: &Inputs, _precision: Precision) -> Tensor {
        self.merge(inputs, &self.trunk.served_output(), Kind::Float)
    }

    /// The trunk on the grid: the same for every record, and at the surge preset's widths (750, four
    /// layers, 1,000 points) the bulk of a prediction's products.
    fn prepare_inference(&mut self, _precision: Precision) {
        self.trunk.prepare();
    }
}

/// POD-DeepONet: `G(eta)(t) = sum_k b_k(eta) phi_k(t) + phi_0(t)` with the POD modes phi_k of the centred
/// training outputs (scaled by their singular value / sqrt(n) so the branch targets are O(1)) and their
/// mean phi_0, both fitted once from the training split and stored as non-trainable variables.
pub struct PodDeepOnet {
    branches: Branches,
    modes: Tensor,
    mean: Tensor,
    /// The training steps' arithmetic (`set_training_precision`).
    train_kind: Kind,
}

impl PodDeepOnet {
    pub fn new(root: &nn::Path, spec: &PodDeepOnetSpec) -> Result<PodDeepOnet> {
        let q = latent(&spec.branch, "the branch net")?;
        if q != spec.modes || spec.modes > spec.io.nt {
            return Err(OperatorError::InvalidSpec(format!(
                "pod-deeponet: the branch's last width ({q}) must equal modes ({}), at most nt ({})",
                spec.modes, spec.io.nt
            )));
        }
        let nt = spec.io.nt as i64;
        let branches = Branches::new(
            root,
            spec.io.nt,
            &spec.branch,
            &spec.ic_branch,
            spec.io.initial_conditions,
            spec.activation,
        )?;
        let modes = root.zeros_no_train("pod_modes", &[spec.modes as i64, nt]);
        let mean = root.zeros_no_train("pod_mean", &[nt]);
        Ok(PodDeepOnet {
            branches,
            modes,
            mean,
            train_kind: Kind::Float,
        })
    }
}

impl NeuralOperator for PodDeepOnet {
    /// A training step's branch in the training precision; the product with the fitted POD modes
    /// (few, and not trained) stays f32, so they are not rounded.
    fn forward(&self, inputs: &Inputs, train: bool) -> Tensor {
        let kind = if train { self.train_kind } else { Kind::Float };
        self.branches
            .forward_in(inputs.eta, inputs.ic, kind)
            .to_kind(Kind::Float)
            .matmul(&self.modes)
            + &self.mean
    }

    fn set_training_precision(&mut self, precision: Precision) -> Result<()> {
        self.train_kind = precision.kind();
        Ok(())
    }

    fn fit_training_data(&mut self, _eta: &Tensor, target: &Tensor) -> Result<()> {
        let (n, _) = target.size2()?;
        let q = self.modes.size()[0];
        if n < q {
            return Err(OperatorError::InvalidSpec(format!(
                "pod-deeponet with {q} modes needs at least {q} training records, the split has {n}"
            )));
        }
        tch::no_grad(|| -> Result<()> {
            let basis = PodBasis::fit(target, q)?;
            let scale = basis.singular.unsqueeze(1) / (n as f64).sqrt();
            self.modes.f_copy_(&(&basis.modes * scale))?;
            self.mean.f_copy_(&basis.mean)?;
            Ok(())
        })
    }
}

/// The output basis of POD-DeepONet: the mean of the training outputs and the first q right singular
/// vectors of the centred outputs (orthonormal rows), with their singular values.
pub struct PodBasis {
    /// `[nt]`
    pub mean: Tensor,
    /// `[q, nt]`, orthonormal rows, by decreasing singular value.
    pub modes: Tensor,
    /// `[q]`
    pub singular: Tensor,
}

impl PodBasis {
    /// `target`: `[n, nt]` training outputs; q <= min(n, nt).
    pub fn fit(target: &Tensor, q: i64) -> Result<PodBasis> {
        let mean = target.mean_dim(0, false, target.kind());
        // svd(some = true): centred = U diag(S) V^T, V `[nt, min(n, nt)]`.
        let (_u, s, v) = (target - &mean).f_svd(true, true)?;
        Ok(PodBasis {
            mean,
            modes: v.tr().narrow(0, 0, q),
            singular: s.narrow(0, 0, q),
        })
    }

    /// The first q modes of this basis (q at most its own count).
    pub fn first(&self, q: i64) -> PodBasis {
        PodBasis {
            mean: self.mean.shallow_clone(),
            modes: self.modes.narrow(0, 0, q),
            singular: self.singular.narrow(0, 0, q),
        }
    }

    /// Each record of `y` (`[m, nt]`) at its closest in the span of the mean and the modes: its
    /// orthogonal projection, the best a POD-DeepONet with this basis can answer whatever its branch.
    pub fn project(&self, y: &Tensor) -> Tensor {
        (y - &self.mean)
            .matmul(&self.modes.tr())
            .matmul(&self.modes)
            + &self.mean
    }
}

/// DeepONet with history: the trunk takes `[t_j, y_{j-n_h}, ..., y_{j-1}]`. Training is teacher-forced
/// on the true past values; prediction starts from the first n_h values and feeds its own outputs back.
pub struct HistoryDeepOnet {
    branches: Branches,
    trunk: Mlp,
    bias: Tensor,
    history: usize,
    noise: f64,
    nt: usize,
    span: f64,
}

impl HistoryDeepOnet {
    pub fn new(root: &nn::Path, spec: &HistoryDeepOnetSpec) -> Result<HistoryDeepOnet> {
        let net = &spec.net;
        check_match(&net.branch, &net.trunk)?;
        if spec.history == 0 || spec.history >= net.io.nt {
            return Err(OperatorError::InvalidSpec(format!(
                "deeponet-history: history must be between 1 and nt - 1 = {}, got {}",
                net.io.nt - 1,
                spec.history
            )));
        }
        let branches = Branches::of(root, net.io.nt, net)?;
        let trunk = trunk(root, 1 + spec.history, net);
        let bias = root.zeros("bias", &[1]);
        Ok(HistoryDeepOnet {
            branches,
            trunk,
            bias,
            history: spec.history,
            noise: spec.history_noise,
            nt: net.io.nt,
            span: net.time_span,
        })
    }

    fn time(&self, j: i64) -> f64 {
        j as f64 / (self.nt - 1) as f64 * self.span
    }
}

impl NeuralOperator for HistoryDeepOnet {
    fn forward(&self, inputs: &Inputs, _train: bool) -> Tensor {
        let b = self.branches.forward(inputs.eta, inputs.ic);
        let batch = b.size()[0];
        let nh = self.history as i64;
        let prefix = match inputs.prefix {
            Some(p) => p.shallow_clone(),
            None => Tensor::zeros([batch, nh], (Kind::Float, b.device())),
        };
        let mut values: Vec<Tensor> = (0..nh).map(|k| prefix.narrow(1, k, 1)).collect();
        for j in nh..self.nt as i64 {
            let t = Tensor::full([batch, 1], self.time(j), (Kind::Float, b.device()));
            let past = &values[values.len() - self.history..];
            let mut parts: Vec<&Tensor> = vec![&t];
            parts.extend(past.iter());
            let trunk_in = Tensor::cat(&parts, 1);
            let y = (&b * self.trunk.forward(&trunk_in)).sum_dim_intlist(1, true, Kind::Float)
                + &self.bias;
            values.push(y);
        }
        Tensor::cat(&values, 1)
    }

    fn sample_error(&self, inputs: &Inputs, target: &Tensor, train: bool) -> (Tensor, Tensor) {
        let b = self.branches.forward(inputs.eta, inputs.ic);
        let (batch, nt) = target.size2().expect("target is [batch, nt]");
        let nh = self.history as i64;
        let steps = nt - nh;
        let mut past = target.unfold(1, nh, 1).narrow(1, 0, steps);
        if train && self.noise > 0.0 {
            past = &past + past.randn_like() * self.noise;
        }
        let t = (Tensor::arange_start(nh, nt, (Kind::Float, target.device()))
            * (self.span / (nt - 1) as f64))
            .view([1, steps, 1])
            .expand([batch, steps, 1], false);
        let tr = self.trunk.forward(&Tensor::cat(&[t, past], 2));
        let y = (tr * b.unsqueeze(1)).sum_dim_intlist(2, false, Kind::Float) + &self.bias;
        let truth = target.narrow(1, nh, steps);
        ((y - &truth).square(), truth)
    }

    fn prefix_len(&self) -> usize {
        self.history
    }
}

#[cfg(test)]
mod tests {
    use super::PodBasis;
    use crate::operators::metrics;
    use tch::{Kind, Tensor};

    /// Records made of a mean and three orthogonal modes (sines of 1, 2 and 3 periods, weights 3, 2, 1)
    /// with random coefficients: three modes reproduce unseen records of that form exactly, two leave
    /// the third mode's share, which the sines' orthogonality makes a closed form.
    #[test]
    fn the_pod_floor_is_zero_in_the_span_and_the_left_out_modes_share_outside_it() {
        tch::manual_seed(3);
        let nt = 200;
        let t = Tensor::arange(nt, (Kind::Double, tch::Device::Cpu))
            * (std::f64::consts::TAU / nt as f64);
        let mean = (&t * 0.5).cos() * 2.0 + 5.0;
        let modes = Tensor::stack(
            &[t.sin() * 3.0, (&t * 2.0).sin() * 2.0, (&t * 3.0).sin()],
            0,
        );
        let records =
            |n: i64| Tensor::randn([n, 3], (Kind::Double, tch::Device::Cpu)).matmul(&modes) + &mean;
        let (train, test) = (records(400), records(50));
        let basis = PodBasis::fit(&train, 3).unwrap();
        // Decreasing singular values, orthonormal modes.
        let s = Vec::<f64>::try_from(&basis.singular).unwrap();
        assert!(s[0] > s[1] && s[1] > s[2] && s[2] > 0.0, "{s:?}");
        let gram = basis.modes.matmul(&basis.modes.tr());
        assert!(
            f64::try_from(
                (gram - Tensor::eye(3, (Kind::Double, tch::Device::Cpu)))
                    .abs()
                    .max()
            )
            .unwrap()
                < 1e-9
        );
        let err = |q: i64| {
            let m = metrics::evaluate(&basis.first(q).project(&test), &test);
            m.mse / f64::try_from((&test - &mean).square().mean(Kind::Double)).unwrap()
        };
        assert!(err(3) < 1e-20, "three modes span the records: {}", err(3));
        // Two modes leave the third, whose share of the fluctuation energy is 1 / (9 + 4 + 1).
        let left = err(2);
        assert!(
            (left - 1.0 / 14.0).abs() < 0.02,
            "two modes leave {left}, expected about 1/14"
        );
        assert!(err(1) > left && err(0) > err(1));
    }
}
