//! Per-channel unit-Gaussian normalisation (the record, the response, each of the 6 initial conditions),
//! fitted on the training split only and stored in the checkpoint so predictions decode identically.
use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor};

/// Mean and standard deviation of each channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelStats {
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
}

impl ChannelStats {
    /// Statistics of `x` as one channel (`None`) or per column of a `[n, channels]` matrix (`Some(1)`). A constant channel (e.g. all-zero initial
    /// conditions) gets std 1 so it passes through as zeros instead of dividing by zero.
    fn fit(x: &Tensor, channel_dim: Option<usize>) -> ChannelStats {
        let x = x.to_kind(Kind::Double);
        let (mean, std): (Vec<f64>, Vec<f64>) = match channel_dim {
            None => (
                vec![x.mean(Kind::Double).double_value(&[])],
                vec![x.std(false).double_value(&[])],
            ),
            Some(_) => {
                let mean = x.mean_dim(0, false, Kind::Double);
                let std = x.std_dim(0, false, false);
                (
                    Vec::<f64>::try_from(&mean).unwrap_or_default(),
                    Vec::<f64>::try_from(&std).unwrap_or_default(),
                )
            }
        };
        let std = std
            .into_iter()
            .map(|s| if s.is_finite() && s > 1e-12 { s } else { 1.0 })
            .collect();
        ChannelStats { mean, std }
    }

    /// `channels` channels of mean 0 and standard deviation 1: values pass through unchanged.
    pub fn identity(channels: usize) -> ChannelStats {
        ChannelStats {
            mean: vec![0.0; channels],
            std: vec![1.0; channels],
        }
    }

    fn tensors(&self) -> (Tensor, Tensor) {
        let m: Vec<f32> = self.mean.iter().map(|&v| v as f32).collect();
        let s: Vec<f32> = self.std.iter().map(|&v| v as f32).collect();
        (Tensor::from_slice(&m), Tensor::from_slice(&s))
    }

    /// `(x - mean) / std`, channels on the last axis.
    pub fn encode(&self, x: &Tensor) -> Tensor {
        let (m, s) = self.tensors();
        (x - m) / s
    }

    /// `x * std + mean`, channels on the last axis.
    pub fn decode(&self, x: &Tensor) -> Tensor {
        let (m, s) = self.tensors();
        x * s + m
    }
}

/// The three normalisers of a model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    /// One channel: the wave record.
    pub eta: ChannelStats,
    /// The response: one channel, or one per response of a multi-response model (in its order).
    pub response: ChannelStats,
    /// Six channels: the initial conditions.
    pub ic: ChannelStats,
}

impl Normalizer {
    /// Values pass through unchanged, for `responses` response channels: for models on untrained
    /// weights, whose cost benchmarks measure (examples/par_predict.rs and the like).
    pub fn identity(responses: usize) -> Normalizer {
        Normalizer {
            eta: ChannelStats::identity(1),
            response: ChannelStats::identity(responses),
            ic: ChannelStats::identity(6),
        }
    }

    /// `eta`, `response`: `[n_train, nt]`; `ic`: `[n_train, 6]` (training split only).
    pub fn fit(eta: &Tensor, response: &Tensor, ic: &Tensor) -> Normalizer {
        Normalizer {
            eta: ChannelStats::fit(eta, None),
            response: ChannelStats::fit(response, None),
            ic: ChannelStats::fit(ic, Some(1)),
        }
    }

    /// As `fit`, for `responses` stacked response-major in `response`: `[n_train, responses * nt]`,
    /// one mean and standard deviation per response.
    pub fn fit_stacked(
        eta: &Tensor,
        response: &Tensor,
        responses: usize,
        ic: &Tensor,
    ) -> Normalizer {
        if responses <= 1 {
            return Normalizer::fit(eta, response, ic);
        }
        let columns = channels_last(response, responses as i64).reshape([-1, responses as i64]);
        Normalizer {
            eta: ChannelStats::fit(eta, None),
            response: ChannelStats::fit(&columns, Some(1)),
            ic: ChannelStats::fit(ic, Some(1)),
        }
    }

    /// Responses in physical units, `[n, responses * nt]` response-major -> normalised, same layout.
    pub fn encode_response(&self, y: &Tensor) -> Tensor {
        self.map_response(y, |c, x| c.encode(x))
    }

    /// The inverse of `encode_response`.
    pub fn decode_response(&self, y: &Tensor) -> Tensor {
        self.map_response(y, |c, x| c.decode(x))
    }

    fn map_response(&self, y: &Tensor, f: impl Fn(&ChannelStats, &Tensor) -> Tensor) -> Tensor {
        let r = self.response.mean.len().max(1) as i64;
        let n = y.size()[0];
        let out = f(&self.response, &channels_last(y, r));
        out.permute([0, 2, 1]).reshape([n, -1])
    }
}

/// `[n, r * nt]` response-major -> `[n, nt, r]`.
fn channels_last(y: &Tensor, r: i64) -> Tensor {
    let n = y.size()[0];
    y.reshape([n, r, -1]).permute([0, 2, 1])
}
