//! `ModelSpec`: the serde description a model is built from and that is saved next to its weights,
//! one variant per model kind of Cao et al. (2023), plus the shared I/O shape (record length, IC form).
//! The paper's hyperparameters live in `presets.rs`; this file only says what can be configured.
use serde::{Deserialize, Serialize};

use super::OperatorError;

/// The record shape every kind shares: `[batch, nt]` in and out, plus `[batch, 6]` initial conditions
/// when `initial_conditions` is true (the paper's "varying initial conditions" cases 6-10).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IoSpec {
    /// Points per record (the paper: 1000 at dt = 0.2 s).
    pub nt: usize,
    /// Varying-IC form: a second branch (DeepONet family), 6 constant channels (FNO, WNO) or 6 extra
    /// input features per step (GRU).
    #[serde(default)]
    pub initial_conditions: bool,
    /// Responses predicted by one network (multi-response form of FNO, WNO, SA-WNO and GRU: one output
    /// channel each), laid out response-major: `[batch, outputs * nt]`. 1, the paper's form, is not
    /// written out, so single-response specs and checkpoints read as before.
    #[serde(default = "one_output", skip_serializing_if = "is_one_output")]
    pub outputs: usize,
}

impl IoSpec {
    /// One response per network (the paper's form).
    pub fn new(nt: usize, initial_conditions: bool) -> IoSpec {
        IoSpec {
            nt,
            initial_conditions,
            outputs: 1,
        }
    }
}

/// Kinds that take the multi-response form (`IoSpec::outputs` > 1): those whose last layer maps a
/// per-time-step feature vector to the response, so more responses are more output channels.
pub const MULTI_RESPONSE_KINDS: [&str; 4] = ["fno", "wno", "sa-wno", "gru"];

fn one_output() -> usize {
    1
}
fn is_one_output(n: &usize) -> bool {
    *n == 1
}

/// Pointwise nonlinearity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    Sin,
    Relu,
    Gelu,
    Tanh,
}

/// Branch/trunk MLP sizes: the widths after the input layer, the last one being the latent size q.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DeepOnetSpec {
    #[serde(flatten)]
    pub io: IoSpec,
    /// Widths of the branch net (wave record in), e.g. `[100, 100, 100]`; the last is q.
    pub branch: Vec<usize>,
    /// Widths of the trunk net (time in); its last width must equal the branch's.
    pub trunk: Vec<usize>,
    /// Hidden widths of the second branch that takes the 6 initial conditions (varying-IC form only;
    /// empty: the record branch's hidden widths); it ends in q and its output is merged with the first branch's by a Hadamard product (MIONet "mul" merge).
    #[serde(default)]
    pub ic_branch: Vec<usize>,
    #[serde(default = "default_sin")]
    pub activation: Activation,
    /// Apply the activation to the trunk's last layer too (DeepXDE does; the paper's W-DeepONet code does not).
    #[serde(default = "yes")]
    pub trunk_last_activation: bool,
    /// Span of the trunk's time coordinate: point j of the record enters as j / (nt - 1) * time_span.
    /// With sine activations and Glorot weights the span sets the trunk's frequency content; the paper's
    /// code feeds raw time in seconds, so the default is the paper's 200 s record.
    #[serde(default = "default_span")]
    pub time_span: f64,
}

/// POD-DeepONet: the trunk is replaced by `modes` POD modes of the centred training outputs plus their mean.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PodDeepOnetSpec {
    #[serde(flatten)]
    pub io: IoSpec,
    /// Branch widths; the last one must equal `modes`.
    pub branch: Vec<usize>,
    pub modes: usize,
    #[serde(default)]
    pub ic_branch: Vec<usize>,
    #[serde(default = "default_sin")]
    pub activation: Activation,
}

/// DeepONet whose trunk also takes the `history` previous response values (teacher-forced in training,
/// autoregressive rollout from the first `history` values at prediction time).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HistoryDeepOnetSpec {
    #[serde(flatten)]
    pub net: DeepOnetSpec,
    /// n_h, the number of past values fed to the trunk (the paper: 5).
    #[serde(default = "default_history")]
    pub history: usize,
    /// Std of Gaussian noise added to the teacher-forced history in training (normalised units), a
    /// standard remedy for rollout drift; 0 disables it.
    #[serde(default)]
    pub history_noise: f64,
}

/// Self-adaptive point weights: one parameter `lam` per output point, loss weight
/// g = sin^2(2 pi lam) (bounded in [0, 1], as the paper's SA-WNO code), maximised by plain gradient
/// ascent while the network minimises, so a point's weight rises in proportion to its error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SelfAdaptiveSpec {
    /// Step size of the gradient ascent on `lam` (per unit of a point's normalised squared error).
    #[serde(default = "default_sa_lr")]
    pub lr: f64,
}

impl Default for SelfAdaptiveSpec {
    fn default() -> Self {
        SelfAdaptiveSpec {
            lr: default_sa_lr(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SaDeepOnetSpec {
    #[serde(flatten)]
    pub net: DeepOnetSpec,
    #[serde(default)]
    pub self_adaptive: SelfAdaptiveSpec,
}

/// W-DeepONet: one-level db1 DWT of input, time grid and output; the latent q is split in halves for
/// the approximation (A) and detail (D) bands ("split_both").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WDeepOnetSpec {
    #[serde(flatten)]
    pub net: DeepOnetSpec,
    /// Mother wavelet of the transform (the paper: "db1").
    #[serde(default = "default_db1")]
    pub wavelet: String,
}

/// FNO 1-D: lifting, `layers` Fourier layers (spectral convolution + pointwise linear), projection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FnoSpec {
    #[serde(flatten)]
    pub io: IoSpec,
    pub width: usize,
    pub layers: usize,
    /// rfft bins kept (original FNO convention), at most (nt + padding) / 2 + 1.
    pub modes: usize,
    #[serde(default = "default_relu")]
    pub activation: Activation,
    /// Hidden width of the projection head.
    #[serde(default = "default_head")]
    pub head_width: usize,
    /// Zero padding on both ends as a fraction of nt (non-periodic records); 0 disables it.
    #[serde(default)]
    pub padding_fraction: f64,
}

/// What a wavelet layer does with the detail bands finer than the coarsest one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FineDetails {
    /// Passed through unchanged (WNO v1, the paper's SA-WNO code).
    PassThrough,
    /// Set to zero (WNO v2).
    Zero,
}

/// WNO 1-D: lifting, `layers` wavelet integral layers (+ pointwise linear), projection.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WnoSpec {
    #[serde(flatten)]
    pub io: IoSpec,
    pub width: usize,
    pub layers: usize,
    /// Decomposition levels of the DWT.
    pub level: usize,
    /// Daubechies wavelet "db1".."db24".
    pub wavelet: String,
    #[serde(default = "default_relu")]
    pub activation: Activation,
    #[serde(default = "default_head")]
    pub head_width: usize,
    #[serde(default = "default_fine")]
    pub fine_details: FineDetails,
    /// Detail bands the layer learns on, counted from the coarsest (1: the coarsest only, WNO v1/v2;
    /// the paper's SA-WNO code learns 3). At most `level`.
    #[serde(default = "one_band")]
    pub learned_details: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SaWnoSpec {
    #[serde(flatten)]
    pub net: WnoSpec,
    #[serde(default)]
    pub self_adaptive: SelfAdaptiveSpec,
}

/// Stacked GRU over time plus a dense head (the paper's recurrent baseline).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GruSpec {
    #[serde(flatten)]
    pub io: IoSpec,
    pub hidden: usize,
    pub layers: usize,
}

/// The classical linear operator (`linear.rs`): an FIR filter over the whole record with a few
/// non-causal taps, plus, per time step, a bias and (varying-IC form) a linear term in the 6 ICs.
/// Fitted in closed form by ridge regression, the ridge chosen on the validation split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinearSpec {
    #[serde(flatten)]
    pub io: IoSpec,
    /// Taps on future wave samples (y(t) depends on eta(t + k), k = 1..=noncausal_taps): the response
    /// leads the elevation at the reference point (50 = 10 s at the paper's dt = 0.2 s). Less than nt.
    #[serde(default = "default_noncausal")]
    pub noncausal_taps: usize,
    /// Taps on the present and past (k = 0..causal_taps-1); at most nt (nt: the whole record).
    pub causal_taps: usize,
    /// Ridge strengths tried, relative to the mean diagonal of the Gram matrix; the one with the
    /// lowest validation MSE is kept.
    #[serde(default = "default_ridge_grid")]
    pub ridge_grid: Vec<f64>,
}

/// One model kind with its hyperparameters; serialised as JSON with a `kind` tag, e.g.
/// `{"kind": "fno", "nt": 1000, "width": 32, "layers": 4, "modes": 50}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum ModelSpec {
    Deeponet(DeepOnetSpec),
    PodDeeponet(PodDeepOnetSpec),
    DeeponetHistory(HistoryDeepOnetSpec),
    SaDeeponet(SaDeepOnetSpec),
    WDeeponet(WDeepOnetSpec),
    Fno(FnoSpec),
    Wno(WnoSpec),
    SaWno(SaWnoSpec),
    Gru(GruSpec),
    Linear(LinearSpec),
}

/// Every kind's tag, as spelled in JSON and on the command line.
pub const KINDS: [&str; 10] = [
    "deeponet",
    "pod-deeponet",
    "deeponet-history",
    "sa-deeponet",
    "w-deeponet",
    "fno",
    "wno",
    "sa-wno",
    "gru",
    "linear",
];

impl ModelSpec {
    pub fn kind(&self) -> &'static str {
        match self {
            ModelSpec::Deeponet(_) => KINDS[0],
            ModelSpec::PodDeeponet(_) => KINDS[1],
            ModelSpec::DeeponetHistory(_) => KINDS[2],
            ModelSpec::SaDeeponet(_) => KINDS[3],
            ModelSpec::WDeeponet(_) => KINDS[4],
            ModelSpec::Fno(_) => KINDS[5],
            ModelSpec::Wno(_) => KINDS[6],
            ModelSpec::SaWno(_) => KINDS[7],
            ModelSpec::Gru(_) => KINDS[8],
            ModelSpec::Linear(_) => KINDS[9],
        }
    }

    pub fn io(&self) -> &IoSpec {
        match self {
            ModelSpec::Deeponet(s) => &s.io,
            ModelSpec::PodDeeponet(s) => &s.io,
            ModelSpec::DeeponetHistory(s) => &s.net.io,
            ModelSpec::SaDeeponet(s) => &s.net.io,
            ModelSpec::WDeeponet(s) => &s.net.io,
            ModelSpec::Fno(s) => &s.io,
            ModelSpec::Wno(s) => &s.io,
            ModelSpec::SaWno(s) => &s.net.io,
            ModelSpec::Gru(s) => &s.io,
            ModelSpec::Linear(s) => &s.io,
        }
    }

    pub fn io_mut(&mut self) -> &mut IoSpec {
        match self {
            ModelSpec::Deeponet(s) => &mut s.io,
            ModelSpec::PodDeeponet(s) => &mut s.io,
            ModelSpec::DeeponetHistory(s) => &mut s.net.io,
            ModelSpec::SaDeeponet(s) => &mut s.net.io,
            ModelSpec::WDeeponet(s) => &mut s.net.io,
            ModelSpec::Fno(s) => &mut s.io,
            ModelSpec::Wno(s) => &mut s.io,
            ModelSpec::SaWno(s) => &mut s.net.io,
            ModelSpec::Gru(s) => &mut s.io,
            ModelSpec::Linear(s) => &mut s.io,
        }
    }

    /// The self-adaptive point-weight settings of the `sa-*` kinds; the trainer owns the weights.
    pub fn self_adaptive(&self) -> Option<&SelfAdaptiveSpec> {
        match self {
            ModelSpec::SaDeeponet(s) => Some(&s.self_adaptive),
            ModelSpec::SaWno(s) => Some(&s.self_adaptive),
            _ => None,
        }
    }

    /// Parses a JSON spec (e.g. the CLI's `--config SPEC.json`).
    pub fn from_json(text: &str) -> Result<ModelSpec, OperatorError> {
        serde_json::from_str(text)
            .map_err(|e| OperatorError::InvalidSpec(format!("model spec JSON: {e}")))
    }
}

fn default_sin() -> Activation {
    Activation::Sin
}
fn default_relu() -> Activation {
    Activation::Relu
}
fn yes() -> bool {
    true
}
fn default_history() -> usize {
    5
}
fn default_sa_lr() -> f64 {
    1e-3
}
fn one_band() -> usize {
    1
}
fn default_noncausal() -> usize {
    50
}
/// Relative ridge strengths of the linear kind's validation search.
pub fn default_ridge_grid() -> Vec<f64> {
    // Up to 100: a full-record filter on a few dozen records needs a strong ridge.
    vec![1e-8, 1e-6, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0]
}
fn default_db1() -> String {
    "db1".to_string()
}
fn default_head() -> usize {
    128
}
fn default_fine() -> FineDetails {
    FineDetails::PassThrough
}
fn default_span() -> f64 {
    200.0
}
