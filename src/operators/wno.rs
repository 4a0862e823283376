//! WNO 1-D (Tripura & Chakraborty 2023) and, with the trainer's point weights, SA-WNO: wavelet integral
//! layers (multi-level DWT, learned channel mixing on the coarsest approximation and the
//! `learned_details` coarsest detail bands: 1 in WNO, 3 in the paper's SA-WNO code; inverse DWT) plus
//! a pointwise path, between a lifting layer and a two-layer projection head.
//! The finer detail bands are passed through unchanged (WNO v1, the paper's SA-WNO code) or zeroed
//! (WNO v2), as the spec's `fine_details` says.
use tch::{nn, Kind, Tensor};

use super::fno;
use super::spec::{Activation, FineDetails, WnoSpec};
use super::wavelet::{CoarseBands, Dwt1d, Wavelet};
use super::{
    activate, grid_channels, stack_outputs, Inputs, NeuralOperator, OperatorError, Result,
};

/// The wavelet integral layer: `[batch, c, n]` -> `[batch, c, n]`. Only the approximation and the coarsest
/// detail band(s) are learned on, so the layer uses the transform's dense coarse-band maps (see
/// `CoarseBands`): the same result as DWT -> mix -> inverse DWT at a fraction of the cost.
pub struct WaveConv1d {
    bands: CoarseBands,
    /// `[c, c, approx_len]` mixing of the approximation.
    w_approx: Tensor,
    /// `[c, c, len]` mixing of each learned detail band, coarsest first.
    w_detail: Vec<Tensor>,
    fine: FineDetails,
}

impl WaveConv1d {
    /// Init as WNO: U[0, 1) / (c * c), real weights.
    pub fn new(
        root: &nn::Path,
        channels: usize,
        bands: &CoarseBands,
        fine: FineDetails,
    ) -> WaveConv1d {
        let c = channels as i64;
        let scale = 1.0 / (channels * channels) as f64;
        let init = nn::Init::Uniform { lo: 0.0, up: scale };
        let la = bands.approx_len as i64;
        // The coarsest band keeps its pre-SA-WNO name, so older checkpoints load.
        let w_detail = bands
            .detail_lens
            .iter()
            .enumerate()
            .map(|(i, &len)| {
                let name = if i == 0 {
                    "weight_detail".to_string()
                } else {
                    format!("weight_detail{}", i + 1)
                };
                root.var(&name, &[c, c, len as i64], init)
            })
            .collect();
        WaveConv1d {
            w_approx: root.var("weight_approx", &[c, c, la], init),
            w_detail,
            bands: bands.clone(),
            fine,
        }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        let la = self.bands.approx_len as i64;
        let coef = x.matmul(&self.bands.analysis);
        let mix = |start: i64, len: i64, w: &Tensor| {
            Tensor::einsum(
                "bix,iox->box",
                &[coef.narrow(2, start, len), w.shallow_clone()],
                None::<i64>,
            )
        };
        let mut parts = vec![mix(0, la, &self.w_approx)];
        let mut offset = la;
        for (w, &len) in self.w_detail.iter().zip(&self.bands.detail_lens) {
            parts.push(mix(offset, len as i64, w));
            offset += len as i64;
        }
        let mixed = Tensor::cat(&parts, 2);
        match self.fine {
            FineDetails::PassThrough => x + (mixed - coef).matmul(&self.bands.synthesis),
            FineDetails::Zero => mixed.matmul(&self.bands.synthesis),
        }
    }
}

pub struct Wno {
    lift: nn::Linear,
    wavelet: Vec<WaveConv1d>,
    pointwise: Vec<nn::Conv1D>,
    head: nn::Linear,
    out: nn::Linear,
    activation: Activation,
}

impl Wno {
    pub fn new(root: &nn::Path, spec: &WnoSpec) -> Result<Wno> {
        if spec.width == 0 || spec.layers == 0 {
            return Err(OperatorError::InvalidSpec(
                "wno: width and layers must be positive".into(),
            ));
        }
        let wavelet = Wavelet::daubechies(&spec.wavelet)?;
        let lift = fno::lift(root, spec.io.initial_conditions, spec.width);
        let dwt = Dwt1d::new(wavelet, spec.io.nt, spec.level, root.device())?;
        let bands = dwt.coarse_bands_n(Kind::Float, spec.learned_details)?;
        let mut layers = Vec::new();
        let mut pointwise = Vec::new();
        for l in 0..spec.layers {
            layers.push(WaveConv1d::new(
                &(root / format!("wavelet{l}")),
                spec.width,
                &bands,
                spec.fine_details,
            ));
            pointwise.push(fno::pointwise(root, l, spec.width));
        }
        let (head, out) = fno::projection(root, spec.width, spec.head_width, spec.io.outputs);
        Ok(Wno {
            lift,
            wavelet: layers,
            pointwise,
            head,
            out,
            activation: spec.activation,
        })
    }
}

impl NeuralOperator for Wno {
    fn forward(&self, inputs: &Inputs, _train: bool) -> Tensor {
        let mut h = grid_channels(inputs)
            .permute([0, 2, 1])
            .apply(&self.lift)
            .permute([0, 2, 1]);
        let last = self.wavelet.len() - 1;
        for (l, (k, w)) in self.wavelet.iter().zip(&self.pointwise).enumerate() {
            h = k.forward(&h) + h.apply(w);
            if l < last {
                h = activate(&h, self.activation);
            }
        }
        let h = activate(&h.permute([0, 2, 1]).apply(&self.head), self.activation);
        stack_outputs(&h.apply(&self.out)).to_kind(Kind::Float)
    }
}
