//! W-DeepONet (Cao et al. 2023, sec. 3.1): one-level DWT (db1 in the paper) of the wave record, the
//! time grid and the response; the branch sees [A, D] of the record, the trunk the approximation of the
//! time grid, and the latent q splits in halves predicting the A and D bands, trained on both.
use tch::{nn, Kind, Tensor};

use super::deeponet::{trunk, Branches, GridTrunk};
use super::spec::WDeepOnetSpec;
use super::wavelet::{Dwt1d, Wavelet};
use super::{Inputs, NeuralOperator, OperatorError, Precision, Result};

/// Band scales (the record's detail band and the response's two bands) are fitted on the training split
/// and kept as non-trainable variables, so the D band, far smaller than A for smooth responses, weighs
/// as much as A in the loss (the role of the paper code's fixed 1e2 / 1e3 factors).
pub struct WDeepOnet {
    dwt: Dwt1d,
    branches: Branches,
    /// On the approximation band of the time grid.
    trunk: GridTrunk,
    bias: Tensor,
    half: i64,
    eta_d_scale: Tensor,
    y_a_scale: Tensor,
    y_d_scale: Tensor,
}

impl WDeepOnet {
    pub fn new(root: &nn::Path, spec: &WDeepOnetSpec) -> Result<WDeepOnet> {
        let net = &spec.net;
        let q = *net.branch.last().unwrap_or(&0);
        if q == 0 || !q.is_multiple_of(2) || net.trunk.last() != Some(&q) {
            return Err(OperatorError::InvalidSpec(format!(
                "w-deeponet: branch and trunk must end in the same even latent width q (split in halves for \
                 the A and D bands), got branch {:?} and trunk {:?}",
                net.branch, net.trunk
            )));
        }
        let nt = net.io.nt;
        let dwt = Dwt1d::new(Wavelet::daubechies(&spec.wavelet)?, nt, 1, root.device())?;
        let la = dwt.approx_len();
        let ld = dwt.detail_lens()[0];
        let branches = Branches::of(root, la + ld, net)?;
        let trunk = trunk(root, 1, net);
        let grid = Tensor::linspace(0.0, net.time_span, nt as i64, (Kind::Float, root.device()))
            .view([1, 1, -1]);
        let (grid_a, _) = dwt.forward(&grid);
        Ok(WDeepOnet {
            dwt,
            branches,
            trunk: GridTrunk::new(trunk, grid_a.view([-1, 1])),
            bias: root.zeros("bias", &[2]),
            half: (q / 2) as i64,
            eta_d_scale: root.ones_no_train("eta_detail_scale", &[1]),
            y_a_scale: root.ones_no_train("response_approx_scale", &[1]),
            y_d_scale: root.ones_no_train("response_detail_scale", &[1]),
        })
    }

    /// Scaled band predictions `([batch, la], [batch, ld])`, with the trunk's output `tr` `[la, q]`.
    fn bands(&self, inputs: &Inputs, tr: &Tensor) -> (Tensor, Tensor) {
        let (a, d) = self.dwt.forward(&inputs.eta.unsqueeze(1));
        let x = Tensor::cat(
            &[a.squeeze_dim(1), d[0].squeeze_dim(1) / &self.eta_d_scale],
            1,
        );
        let b = self.branches.forward(&x, inputs.ic);
        let h = self.half;
        let ua = b.narrow(1, 0, h).matmul(&tr.narrow(1, 0, h).tr()) + self.bias.get(0);
        let ud = b.narrow(1, h, h).matmul(&tr.narrow(1, h, h).tr()) + self.bias.get(1);
        (ua, ud)
    }

    /// The response from the band predictions.
    fn response(&self, inputs: &Inputs, tr: &Tensor) -> Tensor {
        let (ua, ud) = self.bands(inputs, tr);
        let a = (ua * &self.y_a_scale).unsqueeze(1);
        let d = (ud * &self.y_d_scale).unsqueeze(1);
        self.dwt.inverse(&a, &[d]).squeeze_dim(1)
    }
}

fn band_std(x: &Tensor) -> Tensor {
    x.std(true).clamp_min(1e-6).view([1])
}

impl NeuralOperator for WDeepOnet {
    fn forward(&self, inputs: &Inputs, _train: bool) -> Tensor {
        self.response(inputs, &self.trunk.output())
    }

    fn forward_inference(&self, inputs: &Inputs, _precision: Precision) -> Tensor {
        self.response(inputs, &self.trunk.served_output())
    }

    /// The trunk on the grid's approximation band: the same for every record.
    fn prepare_inference(&mut self, _precision: Precision) {
        self.trunk.prepare();
    }

    fn sample_error(&self, inputs: &Inputs, target: &Tensor, _train: bool) -> (Tensor, Tensor) {
        let (ua, ud) = self.bands(inputs, &self.trunk.output());
        let (a, d) = self.dwt.forward(&target.unsqueeze(1));
        let ta = a.squeeze_dim(1) / &self.y_a_scale;
        let td = d[0].squeeze_dim(1) / &self.y_d_scale;
        let err = Tensor::cat(&[(ua - &ta).square(), (ud - &td).square()], 1);
        (err, Tensor::cat(&[ta, td], 1))
    }

    fn fit_training_data(&mut self, eta: &Tensor, target: &Tensor) -> Result<()> {
        tch::no_grad(|| -> Result<()> {
            let (_, de) = self.dwt.forward(&eta.unsqueeze(1));
            let (ay, dy) = self.dwt.forward(&target.unsqueeze(1));
            self.eta_d_scale.f_copy_(&band_std(&de[0]))?;
            self.y_a_scale.f_copy_(&band_std(&ay))?;
            self.y_d_scale.f_copy_(&band_std(&dy[0]))?;
            Ok(())
        })
    }
}
