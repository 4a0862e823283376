//! FNO 1-D (Li et al. 2021, the paper's sec. 3.2): lifting of [record, grid, (ICs)] to `width` channels,
//! `layers` Fourier layers sigma(W h + K h) with K a spectral convolution (no activation after the last),
//! optional zero padding on both ends for non-periodic records, and a two-layer projection head.
use tch::{nn, Kind, Tensor};

use super::spec::{Activation, FnoSpec};
use super::spectral_conv::SpectralConv1d;
use super::{
    activate, grid_channels, stack_outputs, Inputs, NeuralOperator, OperatorError, Precision,
    Result,
};

pub struct Fno {
    lift: nn::Linear,
    spectral: Vec<SpectralConv1d>,
    pointwise: Vec<nn::Conv1D>,
    head: nn::Linear,
    out: nn::Linear,
    activation: Activation,
    pad: i64,
    /// Record length of the spec (the prepared DFT bases are for `nt + 2 pad`).
    nt: i64,
    /// The training steps' arithmetic (`set_training_precision`): Float, or BFloat16.
    train_kind: Kind,
}

/// Input channels of the grid-based kinds: record + time grid (+ 6 ICs).
pub fn grid_in_channels(initial_conditions: bool) -> i64 {
    if initial_conditions {
        8
    } else {
        2
    }
}

// The layers FNO and WNO share around their own: the lift of the input channels to `width`, a 1x1
// convolution beside each layer, and the two-layer projection head. Their var-store names ("lift",
// "pointwise{l}", "head", "out") are those checkpoints hold; each is made where the network's
// construction makes it, so a seed draws the same initial weights as before they were shared.

/// The lifting layer: `grid_in_channels` -> `width`.
pub(super) fn lift(root: &nn::Path, initial_conditions: bool, width: usize) -> nn::Linear {
    let w = width as i64;
    nn::linear(
        root / "lift",
        grid_in_channels(initial_conditions),
        w,
        Default::default(),
    )
}

/// Layer `l`'s pointwise path W: a 1x1 convolution `width` -> `width`.
pub(super) fn pointwise(root: &nn::Path, l: usize, width: usize) -> nn::Conv1D {
    let w = width as i64;
    nn::conv1d(root / format!("pointwise{l}"), w, w, 1, Default::default())
}

/// The projection head: `width` -> `head_width` ("head", activated by the caller) -> `outputs` ("out").
pub(super) fn projection(
    root: &nn::Path,
    width: usize,
    head_width: usize,
    outputs: usize,
) -> (nn::Linear, nn::Linear) {
    let (w, hw) = (width as i64, head_width as i64);
    let head = nn::linear(root / "head", w, hw, Default::default());
    let out = nn::linear(root / "out", hw, outputs as i64, Default::default());
    (head, out)
}

impl Fno {
    pub fn new(root: &nn::Path, spec: &FnoSpec) -> Result<Fno> {
        if spec.width == 0 || spec.layers == 0 {
            return Err(OperatorError::InvalidSpec(
                "fno: width and layers must be positive".into(),
            ));
        }
        if !(0.0..=1.0).contains(&spec.padding_fraction) {
            return Err(OperatorError::InvalidSpec(format!(
                "fno: padding_fraction must be in [0, 1], got {}",
                spec.padding_fraction
            )));
        }
        let pad = (spec.padding_fraction * spec.io.nt as f64).round() as i64;
        let bins = (spec.io.nt as i64 + 2 * pad) / 2 + 1;
        if spec.modes as i64 > bins {
            return Err(OperatorError::InvalidSpec(format!(
                "fno: modes = {} exceeds the {bins} rfft bins of a padded record of {} points",
                spec.modes,
                spec.io.nt as i64 + 2 * pad
            )));
        }
        let lift = lift(root, spec.io.initial_conditions, spec.width);
        let mut spectral = Vec::new();
        let mut pointwise = Vec::new();
        for l in 0..spec.layers {
            spectral.push(SpectralConv1d::new(
                &(root / format!("spectral{l}")),
                spec.width,
                spec.width,
                spec.modes,
            )?);
            pointwise.push(self::pointwise(root, l, spec.width));
        }
        let (head, out) = projection(root, spec.width, spec.head_width, spec.io.outputs);
        Ok(Fno {
            lift,
            spectral,
            pointwise,
            head,
            out,
            activation: spec.activation,
            pad,
            nt: spec.io.nt as i64,
            train_kind: Kind::Float,
        })
    }
}

impl Fno {
    /// The network with its matrix products in `kind` (Float, or BFloat16 for inference) -> `[batch,
    /// outputs * nt]` f32. Activations are laid out `[time, batch, channels]` throughout, so that the lift, each 1x1
    /// convolution, both DFTs of the spectral convolution and the head are plain matrix products with no
    /// permutation of a full activation (the reference layout, `[batch, channels, time]`, needed four per
    /// layer). The lift runs in f32 so that the record is not rounded. `inference`: the spectral layers
    /// use their prepared form where they have one (`prepare_inference`).
    fn run(&self, inputs: &Inputs, kind: Kind, inference: bool) -> Tensor {
        let nt = inputs.eta.size()[1];
        let cast = |t: &Tensor| t.to_kind(kind);
        let linear = |h: &Tensor, l: &nn::Linear| h.linear(&cast(&l.ws), l.bs.as_ref().map(cast));
        let mut h = cast(&grid_channels(inputs).permute([2, 0, 1]).apply(&self.lift));
        if self.pad > 0 {
            h = h.constant_pad_nd([0, 0, 0, 0, self.pad, self.pad]);
        }
        let last = self.spectral.len() - 1;
        for (l, (k, w)) in self.spectral.iter().zip(&self.pointwise).enumerate() {
            let pointwise = h.linear(&cast(&w.ws.squeeze_dim(2)), w.bs.as_ref().map(cast));
            h = if inference {
                k.forward_inference_time_major_into(&h, kind, pointwise)
            } else {
                k.forward_time_major(&h, kind) + pointwise
            };
            if l < last {
                h = activate(&h, self.activation);
            }
        }
        if self.pad > 0 {
            h = h.narrow(0, self.pad, nt);
        }
        let h = activate(&linear(&h, &self.head), self.activation);
        // [time, batch, outputs] -> [batch, time, outputs] -> the response-major layout.
        stack_outputs(&linear(&h, &self.out).transpose(0, 1)).to_kind(Kind::Float)
    }
}

impl NeuralOperator for Fno {
    /// A training step's pass in the training precision (autograd runs the backward products in the
    /// same arithmetic, and the casts of the f32 weights carry their gradients back in f32); every
    /// other pass in f32.
    fn forward(&self, inputs: &Inputs, train: bool) -> Tensor {
        let kind = if train { self.train_kind } else { Kind::Float };
        self.run(inputs, kind, false)
    }

    fn set_training_precision(&mut self, precision: Precision) -> Result<()> {
        self.train_kind = precision.kind();
        Ok(())
    }

    fn forward_inference(&self, inputs: &Inputs, precision: Precision) -> Tensor {
        self.run(inputs, precision.kind(), true)
    }

    /// Each spectral layer's weight block (8 MB per layer at the surge preset's 501 modes, rebuilt per
    /// call otherwise: bench/results/twin.md) and DFT bases, for the padded record length.
    fn prepare_inference(&mut self, precision: Precision) {
        let n = self.nt + 2 * self.pad;
        for k in &mut self.spectral {
            k.prepare_inference(n, precision.kind());
        }
    }

    /// As many records as make a `[time, records, width]` f32 activation twice the size of one core's
    /// L2 cache (`parallel::l2_cache_bytes`, 1 MiB where unknown), from 1 to 16. Measured (libtorch
    /// 2.13, 1 thread, 1,000 paper-FNO predictions, `[1000, 32]` f32 = 128 KiB a record): on the
    /// Intel machine (2 MiB L2) 16 records a pass, where 256 cost 1.4 to 1.8 times more; on the AMD
    /// EPYC (512 KiB L2), interleaved in one process beside another busy process, 8 records 1.05 to
    /// 1.16 s, 4 records 1.14 to 1.29 s, 16 records 1.10 to 1.95 s (bench/results/peers.md).
    fn predict_chunk(&self) -> i64 {
        let l2 = super::parallel::l2_cache_bytes().unwrap_or(1 << 20);
        let record = (self.nt + 2 * self.pad) * self.lift.ws.size()[0] * 4;
        (2 * l2 / record.max(1)).clamp(1, 16)
    }
}
