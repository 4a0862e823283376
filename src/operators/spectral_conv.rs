//! Spectral convolution, the FNO's kernel integral layer (Li et al. 2021): rfft, a learned complex channel
//! mixing on the lowest `modes` bins, zero for the rest, irfft. Weights are stored real with a trailing
//! dim 2 and viewed as complex in `forward`, because libtorch's Adam mishandles complex parameters.
//! `forward` is the reference (rfft, mix, irfft on `[batch, channels, time]`); `forward_time_major` is the
//! fast path the FNO runs on `[time, batch, channels]`: with few modes the truncated DFT and its inverse
//! are two plain matrix products against precomputed bases, which beat rfft/irfft on the CPU (bench/peers).
//! A served model is prepared once (`prepare_inference`): the per-bin weight block, and the bases in the
//! prediction arithmetic, are built at load instead of on every call; training never uses that form.
use std::sync::OnceLock;

use tch::{nn, Kind, Tensor};

use super::{OperatorError, Result};

pub struct SpectralConv1d {
    /// `[in, out, modes, 2]` (real, imaginary).
    weight: Tensor,
    modes: i64,
    /// Truncated DFT bases for the record length of the first time-major call (not variables: they are
    /// rebuilt from `modes` and the length, so checkpoints do not change).
    dft: OnceLock<Dft>,
    /// The inference form (`prepare_inference`), used by `forward_inference_time_major` only.
    prepared: Option<Prepared>,
}

/// What a call would otherwise derive from the weights: the block of `block()` in the prediction
/// arithmetic, and for the DFT path the bases for the record length the model runs on, in it too.
struct Prepared {
    kind: Kind,
    block: Tensor,
    dft: Option<(i64, Tensor, Tensor)>,
}

/// `forward`: `[2 modes, n]`, rows cos then -sin, so `forward @ x` is `[Re X_k; Im X_k]` of the rfft.
/// `inverse`: `[n, 2 modes]`, irfft ("backward" norm) of a spectrum that is zero past `modes`.
struct Dft {
    n: i64,
    forward: Tensor,
    inverse: Tensor,
}

impl Dft {
    fn new(n: i64, modes: i64) -> Dft {
        let (nu, m) = (n as usize, modes as usize);
        let mut fwd = vec![0f32; 2 * m * nu];
        let mut inv = vec![0f32; nu * 2 * m];
        for k in 0..m {
            // irfft counts bins 1..n/2 twice (their conjugates); DC and the Nyquist bin of even n once,
            // and ignores their imaginary parts.
            let edge = k == 0 || 2 * k == nu;
            let c = if edge { 1.0 } else { 2.0 } / n as f64;
            for t in 0..nu {
                // (k t) mod n keeps the angle exact for long records.
                let theta = 2.0 * std::f64::consts::PI * ((k * t) % nu) as f64 / n as f64;
                let (sin, cos) = if edge {
                    (0.0, theta.cos())
                } else {
                    theta.sin_cos()
                };
                fwd[k * nu + t] = cos as f32;
                fwd[(m + k) * nu + t] = -sin as f32;
                inv[t * 2 * m + k] = (c * cos) as f32;
                inv[t * 2 * m + m + k] = (-c * sin) as f32;
            }
        }
        Dft {
            n,
            forward: Tensor::from_slice(&fwd).view([2 * modes, n]),
            inverse: Tensor::from_slice(&inv).view([n, 2 * modes]),
        }
    }
}

/// The DFT costs 4 modes n multiply-adds per channel against rfft/irfft's O(n log n) plus the zero
/// padding of the spectrum; measured on libtorch 2.13 CPU (1 thread, 32 channels, n = 1000, 16 records)
/// the matrix products win up to about 80 modes: 1.6 ms against 1.9 ms at 50 modes, 2.9 against 2.5
/// at 100, 14.3 against 2.0 at 501.
fn dft_pays(modes: i64, n: i64) -> bool {
    modes * 12 <= n
}

/// Whether a prediction pass of `records` records in `kind` takes rfft/irfft although the modes are few
/// enough for the DFT (`dft_pays`): in f32, passes of up to 8 records. The DFT's products cost the same
/// per record at any pass size, rfft/irfft's fixed cost per call is spread over the records, and a
/// small pass's `[batch, channels, time]` copy stays in cache. Measured on an AMD EPYC Zen 5 (libtorch
/// 2.13, 1 thread, 32 channels, n = 1000, 50 modes, `examples/spectral_paths`), forward in ms, DFT
/// against rfft: 1 record 0.204 / 0.130, 2 records 0.365 / 0.251, 4 records 0.671 / 0.479, 8 records
/// 1.377 / 1.123, 16 records 2.88-2.92 / 3.14-3.47, 20 records 3.57 / 3.95. In bf16 the DFT's products
/// are the faster (1 record 0.104 ms), and training (20 records a batch, forward and backward: 9.8
/// against 12.0 ms) keeps the DFT.
fn rfft_pays_for(records: i64, kind: Kind) -> bool {
    kind == Kind::Float && records <= 8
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
            dft: OnceLock::new(),
            prepared: None,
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
        self.forward_with(x, &self.block())
    }

    fn forward_with(&self, x: &Tensor, block: &Tensor) -> Tensor {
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
        // [m, batch, 2 * out] -> [batch, out, m, 2] -> complex [batch, out, m].
        let mixed = xr
            .bmm(block)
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

    /// `[m, 2 in, 2 out]`: per bin, `[[Wr, Wi], [-Wi, Wr]]`, so that `[re, im] @ block` is the complex product.
    fn block(&self) -> Tensor {
        let wr = self.weight.select(3, 0).permute([2, 0, 1]);
        let wi = self.weight.select(3, 1).permute([2, 0, 1]);
        Tensor::cat(
            &[Tensor::cat(&[&wr, &wi], 2), Tensor::cat(&[-&wi, wr], 2)],
            1,
        )
    }

    /// `[n, batch, in]` -> `[n, batch, out]` in `kind` (Float, or BFloat16 for inference), the same map as
    /// `forward`. With few modes (see `dft_pays`) every step is one matrix product on memory laid out for
    /// it: `[2m, n] @ [n, batch * in]`, the per-bin block product, `[n, 2m] @ [2m, batch * out]`; only the
    /// small spectra are permuted. Otherwise it goes through `forward` and back. The training path: the
    /// block is built from the weights on every call, so gradients reach them.
    pub fn forward_time_major(&self, h: &Tensor, kind: Kind) -> Tensor {
        let n = h.size()[0];
        if !dft_pays(self.modes, n) {
            return self.rfft_time_major(h, &self.block(), kind);
        }
        let fresh;
        let dft = match self.dft.get_or_init(|| Dft::new(n, self.modes)) {
            d if d.n == n => d,
            _ => {
                fresh = Dft::new(n, self.modes);
                &fresh
            }
        };
        self.dft_time_major(
            h,
            &dft.forward.to_kind(kind),
            &self.block().to_kind(kind),
            &dft.inverse.to_kind(kind),
        )
    }

    /// `forward_time_major` for predictions (under no-grad): with the prepared form of
    /// `prepare_inference` (same arithmetic, same length) nothing is rebuilt from the weights; without it,
    /// or for another length or arithmetic, it is `forward_time_major`. Either way an f32 pass of up to
    /// 8 records takes rfft/irfft (`rfft_pays_for`).
    pub fn forward_inference_time_major(&self, h: &Tensor, kind: Kind) -> Tensor {
        let n = h.size()[0];
        let small = dft_pays(self.modes, n) && rfft_pays_for(h.size()[1], kind);
        let Some(p) = self.prepared.as_ref().filter(|p| p.kind == kind) else {
            // The same algorithm as the prepared form, so that both give the same numbers.
            return match small {
                true => self.rfft_time_major(h, &self.block(), kind),
                false => self.forward_time_major(h, kind),
            };
        };
        match &p.dft {
            Some(_) if small => self.rfft_time_major(h, &p.block, kind),
            Some((len, forward, inverse)) if *len == n => {
                self.dft_time_major(h, forward, &p.block, inverse)
            }
            None if !dft_pays(self.modes, n) => self.rfft_time_major(h, &p.block, kind),
            _ => self.forward_time_major(h, kind),
        }
    }

    /// `forward_inference_time_major(h, kind) + acc` for `acc` `[time, batch, out]` (contiguous; taken,
    /// and on the prepared DFT path written in place, so under no-grad only): there, in f32, the inverse
    /// DFT's product accumulates into `acc` (one GEMM with beta = 1, not a product, a new tensor and an
    /// add: paper FNO predictions x1.11-1.14, bench/results/peers.md). The same sums in f32 rounding;
    /// in bf16 one rounding instead of two would move the result by bf16's precision, so bf16 adds.
    pub fn forward_inference_time_major_into(&self, h: &Tensor, kind: Kind, acc: Tensor) -> Tensor {
        let n = h.size()[0];
        match self.prepared.as_ref().filter(|p| p.kind == kind) {
            Some(Prepared {
                dft: Some((len, forward, inverse)),
                block,
                ..
            }) if *len == n
                && kind == Kind::Float
                && acc.kind() == kind
                && acc.is_contiguous()
                && !rfft_pays_for(h.size()[1], kind) =>
            {
                let (b, o) = (acc.size()[1], acc.size()[2]);
                let y = self.dft_modes_time_major(h, forward, block);
                let mut acc2 = acc.view([n, b * o]);
                let _ = acc2.addmm_(inverse, &y);
                acc
            }
            _ => self.forward_inference_time_major(h, kind) + acc,
        }
    }

    /// Builds the inference form for records of `n` points (the padded length the model runs on) in
    /// `kind`: the weight block, and the DFT bases where the DFT path is taken. For a model whose weights
    /// no longer change (a checkpoint loaded for serving): nothing invalidates it, and training's
    /// `forward_time_major` never reads it. Preparing again replaces it (another arithmetic).
    pub fn prepare_inference(&mut self, n: i64, kind: Kind) {
        let prepared = tch::no_grad(|| {
            // The rfft path runs its product in f32 whatever the arithmetic (see `rfft_time_major`).
            let block_kind = if dft_pays(self.modes, n) {
                kind
            } else {
                Kind::Float
            };
            let block = self.block().to_kind(block_kind).contiguous();
            let dft = dft_pays(self.modes, n).then(|| {
                let d = Dft::new(n, self.modes);
                (n, d.forward.to_kind(kind), d.inverse.to_kind(kind))
            });
            Prepared { kind, block, dft }
        });
        self.prepared = Some(prepared);
    }

    /// Whether `prepare_inference` has run.
    pub fn is_prepared(&self) -> bool {
        self.prepared.is_some()
    }

    /// The rfft path in the time-major layout (f32 FFTs; the result in `kind`).
    fn rfft_time_major(&self, h: &Tensor, block: &Tensor, kind: Kind) -> Tensor {
        self.forward_with(
            &h.permute([1, 2, 0]).to_kind(Kind::Float),
            &block.to_kind(Kind::Float),
        )
        .permute([2, 0, 1])
        .to_kind(kind)
    }

    /// The DFT path with its three operands in the arithmetic of `h`'s products.
    fn dft_time_major(
        &self,
        h: &Tensor,
        forward: &Tensor,
        block: &Tensor,
        inverse: &Tensor,
    ) -> Tensor {
        let (n, b, _) = h
            .size3()
            .expect("spectral convolution input is [time, batch, channels]");
        let o = self.weight.size()[1];
        inverse
            .matmul(&self.dft_modes_time_major(h, forward, block))
            .view([n, b, o])
    }

    /// The DFT path up to its inverse product: the output's modes, `[2 modes, batch * out]`.
    fn dft_modes_time_major(&self, h: &Tensor, forward: &Tensor, block: &Tensor) -> Tensor {
        let (n, b, i) = h
            .size3()
            .expect("spectral convolution input is [time, batch, channels]");
        let (o, m) = (self.weight.size()[1], self.modes);
        let x = forward
            .matmul(&h.reshape([n, b * i]))
            .view([2, m, b, i])
            .permute([1, 2, 0, 3])
            .reshape([m, b, 2 * i]);
        x.bmm(block)
            .view([m, b, 2, o])
            .permute([2, 0, 1, 3])
            .reshape([2 * m, b * o])
    }
}
