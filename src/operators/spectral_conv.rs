//! Spectral convolution, the FNO's kernel integral layer (Li et al. 2021): rfft, a learned complex channel
//! mixing on the lowest `modes` bins, zero for the rest, irfft. Weights are stored real with a trailing
//! dim 2 and viewed as complex in `forward`, because libtorch's Adam mishandles complex parameters.
use tch::{nn, Kind, Tensor};

use super::{OperatorError, Result};

pub struct SpectralConv1d {
    /// `[in, out, modes, 2]` (real, imaginary).
    weight: Tensor,
    modes: i64,
}

impl SpectralConv1d {
    /// Init as the original FNO: both parts U[0, 1) / (in * out).
    pub fn new(
        root: &nn::Path,
        in_channels: usize,
        out_channels: usize,
        modes: usize,
    ) -> Result<SpectralConv1d> {
        if modes == 0 {
            return Err(OperatorError::InvalidSpec(
                "spectral convolution needs at least 1 mode".into(),
            ));
        }
        let scale = 1.0 / (in_channels * out_channels) as f64;
        let weight = root.var(
            "weight",
            &[in_channels as i64, out_channels as i64, modes as i64, 2],
            nn::Init::Uniform { lo: 0.0, up: scale },
        );
        Ok(SpectralConv1d {
            weight,
            modes: modes as i64,
        })
    }

    pub fn modes(&self) -> usize {
        self.modes as usize
    }

    /// Direct access for tests that set known weights.
    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    /// `[batch, in, n]` -> `[batch, out, n]`; requires `modes <= n / 2 + 1` (checked by the model).
    /// The complex product sum_i x[b, i, k] W[i, o, k] is done as one real batched matmul per bin,
    /// `[re, im] @ [[Wr, Wi], [-Wi, Wr]]`, which libtorch's CPU kernels run far faster than a complex einsum.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        let (b, _, n) = x
            .size3()
            .expect("spectral convolution input is [batch, channels, time]");
        let (i, o, m) = (self.weight.size()[0], self.weight.size()[1], self.modes);
        let bins = n / 2 + 1;
        let x_ft = x.fft_rfft(Some(n), -1, "backward").narrow(2, 0, m);
        // [batch, in, m, 2] -> [m, batch, 2 * in] as [re..., im...].
        let xr = x_ft
            .view_as_real()
            .permute([2, 0, 3, 1])
            .reshape([m, b, 2 * i]);
        let wr = self.weight.select(3, 0).permute([2, 0, 1]);
        let wi = self.weight.select(3, 1).permute([2, 0, 1]);
        let block = Tensor::cat(
            &[Tensor::cat(&[&wr, &wi], 2), Tensor::cat(&[-&wi, wr], 2)],
            1,
        );
        // [m, batch, 2 * out] -> [batch, out, m, 2] -> complex [batch, out, m].
        let mixed = xr
            .bmm(&block)
            .view([m, b, 2, o])
            .permute([1, 3, 0, 2])
            .contiguous()
            .view_as_complex();
        let out_ft = if m < bins {
            let zeros = Tensor::zeros([b, o, bins - m], (Kind::ComplexFloat, x.device()));
            Tensor::cat(&[mixed, zeros], 2)
        } else {
            mixed
        };
        out_ft.fft_irfft(Some(n), -1, "backward")
    }
}
