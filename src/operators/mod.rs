//! Neural operators of Cao et al. (2023) in tch: the operator interface every kind implements, the
//! error type of this layer, and `build`, which turns a `ModelSpec` into a network inside a VarStore.
//! Models see normalised tensors only; physical units are the normaliser's and the trainer's business.
pub mod checkpoint;
pub mod daubechies;
pub mod deeponet;
pub mod fno;
pub mod gru;
pub mod linear;
pub mod metrics;
pub mod normalizer;
mod parallel;
pub mod presets;
pub mod resume;
pub mod spec;
pub mod spectral_conv;
pub mod split;
pub mod synthetic;
pub mod trainer;
pub mod wavelet;
pub mod wdeeponet;
pub mod wno;

pub use checkpoint::{
    load_checkpoint, predict, predict_with_prefix, save_checkpoint, TrainedModel,
};
pub use linear::{predictability, Predictability};
pub use metrics::{skill, Metrics, SampleMetrics};
pub use normalizer::Normalizer;
pub use parallel::{l2_cache_bytes, set_predict_chunk, set_split_records, split_records};
pub use presets::{preset, Preset};
pub use spec::*;
pub use split::dataset_fingerprint;
pub use trainer::{
    process_cpu_seconds, train, Budget, CancelFlag, EpochProgress, Loss, LrSchedule,
    ResponseMetrics, StartFrom, TrainOptions, TrainOutcome, Training, WarmStart,
};

use tch::{nn, Tensor};

/// Everything that can go wrong in this layer, with a message a person can act on.
#[derive(Debug, thiserror::Error)]
pub enum OperatorError {
    #[error("invalid model spec: {0}")]
    InvalidSpec(String),
    #[error("invalid training options: {0}")]
    InvalidOptions(String),
    #[error("shape mismatch for {what}: expected {expected}, got {got}")]
    Shape {
        what: String,
        expected: String,
        got: String,
    },
    #[error("dataset problem: {0}")]
    Dataset(String),
    #[error("checkpoint {path}: {message}")]
    Checkpoint { path: String, message: String },
    #[error("training was cancelled")]
    Cancelled,
    #[error("training diverged: loss became {0} at epoch {1}; lower the learning rate or enable gradient clipping")]
    Diverged(f64, usize),
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    #[error("i/o on {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
}

pub type Result<T> = std::result::Result<T, OperatorError>;

/// A normalised batch as an operator sees it.
pub struct Inputs<'a> {
    /// `[batch, nt]` wave elevation (normalised).
    pub eta: &'a Tensor,
    /// `[batch, 6]` initial conditions (normalised); `Some` exactly when the spec has the varying-IC form.
    pub ic: Option<&'a Tensor>,
    /// `[batch, prefix_len()]` the first response values (normalised), for autoregressive kinds.
    pub prefix: Option<&'a Tensor>,
}

impl Inputs<'_> {
    /// `f` of rows `start..start + len` of every input (views, no copy).
    pub(crate) fn with_rows<R>(&self, start: i64, len: i64, f: impl FnOnce(&Inputs) -> R) -> R {
        let take = |t: &Tensor| t.narrow(0, start, len);
        let (eta, ic, prefix) = (take(self.eta), self.ic.map(take), self.prefix.map(take));
        f(&Inputs {
            eta: &eta,
            ic: ic.as_ref(),
            prefix: prefix.as_ref(),
        })
    }
}

/// Arithmetic of predictions (`TrainedModel::set_precision`) and of training steps
/// (`TrainOptions::precision`). `Bf16` runs the FNO's matrix products in bfloat16 (oneDNN uses AMX or
/// AVX-512 BF16 where the CPU has them) with f32 accumulation; its effect on predictions is checked in
/// tests/ops_fast_paths.rs. Other kinds predict in f32 whatever is asked, and train in f32 only
/// (`BF16_TRAINING_KINDS`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    #[default]
    F32,
    Bf16,
}

impl Precision {
    pub fn kind(self) -> tch::Kind {
        match self {
            Precision::F32 => tch::Kind::Float,
            Precision::Bf16 => tch::Kind::BFloat16,
        }
    }
}

/// The kinds that train in bfloat16 (`TrainOptions::precision`): mixed precision as PyTorch's
/// autocast does it, the weights, the optimiser and the loss in f32, each training step's matrix
/// products (forward and backward) in bf16 with f32 accumulation. Validation, test and the trained
/// model's predictions stay f32 (or the prediction precision).
pub const BF16_TRAINING_KINDS: &[&str] = &["fno", "deeponet", "sa-deeponet", "pod-deeponet"];

/// Refuses a training precision `kind` has no path for, naming the kinds that have one.
pub fn check_training_precision(
    kind: &str,
    precision: Precision,
) -> std::result::Result<(), String> {
    if precision == Precision::F32 || BF16_TRAINING_KINDS.contains(&kind) {
        return Ok(());
    }
    Err(format!(
        "precision {precision}: {kind} trains in f32 only; bf16 training is for {}",
        BF16_TRAINING_KINDS.join(", ")
    ))
}

/// Why bf16 is slow on this CPU, for a warning where it is asked for (see `native_bf16`).
/// Measured with examples/par_predict.rs (paper FNO, 64 records, one thread) on an AMD EPYC (Zen 3):
/// 3.6 s in bf16 against 0.13-0.17 s in f32.
pub const NO_NATIVE_BF16: &str =
    "this CPU has neither AMX-BF16 nor AVX512-BF16, so libtorch emulates \
    bfloat16 products: measured 25 times slower than f32 on such a CPU; use f32";

/// Whether this CPU multiplies bfloat16 natively (AMX-BF16 or AVX512-BF16 among /proc/cpuinfo's flags),
/// the only case where `Precision::Bf16` is faster than f32. Off Linux, unknown, taken as yes.
pub fn native_bf16() -> bool {
    match std::fs::read_to_string("/proc/cpuinfo") {
        Ok(info) => info.lines().filter(|l| l.starts_with("flags")).any(|l| {
            l.split_whitespace()
                .any(|f| f == "amx_bf16" || f == "avx512_bf16")
        }),
        Err(_) => true,
    }
}

impl std::fmt::Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Precision::F32 => "f32",
            Precision::Bf16 => "bf16",
        })
    }
}

impl std::str::FromStr for Precision {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Precision, String> {
        match s {
            "f32" => Ok(Precision::F32),
            "bf16" => Ok(Precision::Bf16),
            other => Err(format!("precision must be f32 or bf16, got {other:?}")),
        }
    }
}

/// The interface the trainer and the checkpoint code use; they know nothing else of a model.
pub trait NeuralOperator: Send {
    /// `[batch, nt]` response prediction (normalised units).
    fn forward(&self, inputs: &Inputs, train: bool) -> Tensor;

    /// The training objective's terms per record: `([batch, points] squared error, [batch, points]
    /// target)`, both in the domain the kind trains on. Kinds that train on a different target than
    /// their time-domain output (teacher forcing, wavelet coefficients) override this; the target is
    /// what a relative-L2 loss divides by.
    fn sample_error(&self, inputs: &Inputs, target: &Tensor, train: bool) -> (Tensor, Tensor) {
        let out = self.forward(inputs, train);
        ((out - target).square(), target.shallow_clone())
    }

    /// Squared error per output point, averaged over the batch: `[points]`. The trainer takes the
    /// mean (or the self-adaptive weighted mean).
    fn pointwise_error(&self, inputs: &Inputs, target: &Tensor, train: bool) -> Tensor {
        self.sample_error(inputs, target, train)
            .0
            .mean_dim(0, false, tch::Kind::Float)
    }

    /// The arithmetic of the training steps' forward and backward passes (`forward` with `train`);
    /// `forward` without `train` (validation, test) stays f32. Kinds without a reduced-precision
    /// training path (all but `BF16_TRAINING_KINDS`) keep this default, which refuses all but f32.
    fn set_training_precision(&mut self, precision: Precision) -> Result<()> {
        match precision {
            Precision::F32 => Ok(()),
            Precision::Bf16 => Err(OperatorError::InvalidOptions(format!(
                "precision bf16: this kind trains in f32 only; bf16 training is for {}",
                BF16_TRAINING_KINDS.join(", ")
            ))),
        }
    }

    /// `forward` for predictions (called under no-grad) in the given arithmetic; kinds without a
    /// reduced-precision path run `forward` in f32.
    fn forward_inference(&self, inputs: &Inputs, _precision: Precision) -> Tensor {
        self.forward(inputs, false)
    }

    /// Builds, once, what `forward_inference` in `precision` would otherwise derive from the weights on
    /// every call (an FNO's spectral weight blocks and DFT bases, a DeepONet's trunk on its time grid).
    /// Only for a model whose weights no longer change, a checkpoint loaded for serving: nothing
    /// invalidates it, and `forward` (training) never reads it. Kinds with nothing to prepare keep
    /// this default.
    fn prepare_inference(&mut self, _precision: Precision) {}

    /// Records per forward pass at prediction time, per libtorch thread: bounds memory for long inputs.
    /// 256 for most kinds (a recurrent kind's per-step cost hardly grows with the batch); the FNO
    /// overrides it to stay in cache.
    fn predict_chunk(&self) -> i64 {
        256
    }

    /// Number of leading response values the model needs at prediction time (0 for most kinds).
    fn prefix_len(&self) -> usize {
        0
    }

    /// Fits data-derived, non-trainable state from the training split (POD modes, band scales).
    /// `eta`, `target`: `[n_train, nt]` normalised.
    fn fit_training_data(&mut self, _eta: &Tensor, _target: &Tensor) -> Result<()> {
        Ok(())
    }
}

/// Builds the network a spec describes, with its variables under `root`.
pub fn build(spec: &ModelSpec, root: &nn::Path) -> Result<Box<dyn NeuralOperator>> {
    validate(spec)?;
    Ok(match spec {
        ModelSpec::Deeponet(s) => Box::new(deeponet::DeepOnet::new(root, s)?),
        ModelSpec::SaDeeponet(s) => Box::new(deeponet::DeepOnet::new(root, &s.net)?),
        ModelSpec::PodDeeponet(s) => Box::new(deeponet::PodDeepOnet::new(root, s)?),
        ModelSpec::DeeponetHistory(s) => Box::new(deeponet::HistoryDeepOnet::new(root, s)?),
        ModelSpec::WDeeponet(s) => Box::new(wdeeponet::WDeepOnet::new(root, s)?),
        ModelSpec::Fno(s) => Box::new(fno::Fno::new(root, s)?),
        ModelSpec::Wno(s) => Box::new(wno::Wno::new(root, s)?),
        ModelSpec::SaWno(s) => Box::new(wno::Wno::new(root, &s.net)?),
        ModelSpec::Gru(s) => Box::new(gru::Gru::new(root, s)?),
        ModelSpec::Linear(s) => Box::new(linear::Linear::new(root, s)?),
    })
}

fn validate(spec: &ModelSpec) -> Result<()> {
    let io = spec.io();
    if io.nt < 2 {
        return Err(OperatorError::InvalidSpec(format!(
            "nt must be at least 2 points per record, got {}",
            io.nt
        )));
    }
    if io.outputs == 0 {
        return Err(OperatorError::InvalidSpec(
            "outputs must be at least 1 response".into(),
        ));
    }
    if io.outputs > 1 && !MULTI_RESPONSE_KINDS.contains(&spec.kind()) {
        return Err(OperatorError::InvalidSpec(format!(
            "{} predicts one response per network; the multi-response form (outputs = {}) is available for {MULTI_RESPONSE_KINDS:?}",
            spec.kind(),
            io.outputs
        )));
    }
    Ok(())
}

/// Applies an activation. GELU is the tanh form: the erf form returns values around -1e-44 for inputs
/// near -14, float32 denormals that slow every later CPU kernel by an order of magnitude; the tanh form
/// saturates to exact zeros (it differs from the erf form by less than 1e-3).
pub fn activate(x: &Tensor, act: Activation) -> Tensor {
    match act {
        Activation::Sin => x.sin(),
        Activation::Relu => x.relu(),
        Activation::Gelu => x.gelu("tanh"),
        Activation::Tanh => x.tanh(),
    }
}

/// Checks that a tensor has the expected 2-D shape; used on inputs that come from outside.
pub fn check_shape(what: &str, t: &Tensor, expected: &[i64]) -> Result<()> {
    let got = t.size();
    if got != expected {
        return Err(OperatorError::Shape {
            what: what.to_string(),
            expected: format!("{expected:?}"),
            got: format!("{got:?}"),
        });
    }
    Ok(())
}

/// `[batch, nt, outputs]` per-step outputs of a network's last layer -> the response-major
/// `[batch, outputs * nt]` layout the trainer and the checkpoint work with (`[batch, nt]` for one response).
pub fn stack_outputs(y: &Tensor) -> Tensor {
    let b = y.size()[0];
    y.permute([0, 2, 1]).reshape([b, -1])
}

/// `[batch, channels, time]` input of the grid-based kinds (FNO, WNO): the record, a time coordinate in
/// [0, 1] and, in the varying-IC form, the 6 initial conditions repeated along time.
pub fn grid_channels(inputs: &Inputs) -> Tensor {
    let (b, nt) = inputs.eta.size2().expect("eta is [batch, nt]");
    let grid = Tensor::linspace(0.0, 1.0, nt, (tch::Kind::Float, inputs.eta.device()))
        .view([1, 1, nt])
        .expand([b, 1, nt], false);
    let mut parts = vec![inputs.eta.unsqueeze(1), grid];
    if let Some(ic) = inputs.ic {
        parts.push(ic.unsqueeze(2).expand([b, 6, nt], false));
    }
    Tensor::cat(&parts, 1)
}
