//! A trained model and its self-describing checkpoint directory: `weights.safetensors` (every variable,
//! data-derived buffers included) and `model.json` (ModelSpec, response, normaliser statistics, dataset
//! fingerprint, format version). Loading rebuilds the network from the spec and refuses any mismatch.
use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use tch::{nn, Device, Kind, Tensor};

use super::normalizer::Normalizer;
use super::parallel::{self, Shared};
use super::spec::ModelSpec;
use super::{build, check_shape, Inputs, NeuralOperator, OperatorError, Precision, Result};
use crate::dataset::Response;

pub const FORMAT: &str = "seakeep-operator";
pub const FORMAT_VERSION: u32 = 1;
const WEIGHTS: &str = "weights.safetensors";
const META: &str = "model.json";

/// Fewest records worth a thread of their own at prediction time: a few FNO passes (`predict_chunk`).
const MIN_RECORDS_PER_THREAD: i64 = 16;

/// `TrainedModel::forward_chunked` for any network, `chunk` records a pass: `[n, outputs * nt]`
/// normalised, for n > 0.
fn forward_chunked(
    net: &dyn NeuralOperator,
    inputs: &Inputs,
    precision: Precision,
    chunk: i64,
) -> Tensor {
    let n = inputs.eta.size()[0];
    tch::no_grad(|| {
        let passes: Vec<Tensor> = (0..n)
            .step_by(chunk as usize)
            .map(|start| {
                inputs.with_rows(start, chunk.min(n - start), |pass| {
                    net.forward_inference(pass, precision)
                })
            })
            .collect();
        Tensor::cat(&passes, 0)
    })
}

/// Everything but the weights: the content of `model.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    pub format: String,
    pub format_version: u32,
    pub spec: ModelSpec,
    /// The response (the first one of a multi-response model).
    pub response: Response,
    /// Every response of a multi-response model, in its output order (`spec.io().outputs` of them);
    /// empty for a single-response model, whose response is `response`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub responses: Vec<Response>,
    pub normalizer: Normalizer,
    /// SHA-256 of the training dataset's arrays (see `trainer::dataset_fingerprint`).
    pub dataset_fingerprint: String,
    /// Physical-unit mean of the first `prefix_len` training responses: the default start of an
    /// autoregressive rollout when neither a prefix nor usable initial conditions are given.
    pub prefix_mean: Vec<f64>,
    /// Time step of the training records, s (for the IC-derived rollout start).
    pub dt_s: f64,
    pub parameters: i64,
}

/// A network with its normaliser, ready to predict in physical units.
pub struct TrainedModel {
    pub meta: CheckpointMeta,
    vs: nn::VarStore,
    net: Box<dyn NeuralOperator>,
    /// Arithmetic of `predict_tensor` (f32 unless the caller asks for bf16).
    precision: Precision,
    /// Whether `prepare_for_inference` ran (a later `set_precision` or `restore` prepares again).
    prepared: bool,
}

impl std::fmt::Debug for TrainedModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrainedModel")
            .field("meta", &self.meta)
            .finish_non_exhaustive()
    }
}

impl TrainedModel {
    /// Builds an untrained network for `spec` (the trainer's starting point).
    pub fn new(
        spec: &ModelSpec,
        response: Response,
        normalizer: Normalizer,
        dataset_fingerprint: String,
    ) -> Result<TrainedModel> {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = build(spec, &vs.root())?;
        let parameters = vs
            .trainable_variables()
            .iter()
            .map(|t| t.numel() as i64)
            .sum();
        let meta = CheckpointMeta {
            format: FORMAT.into(),
            format_version: FORMAT_VERSION,
            spec: spec.clone(),
            response,
            responses: vec![],
            normalizer,
            dataset_fingerprint,
            prefix_mean: vec![],
            dt_s: 1.0,
            parameters,
        };
        Ok(TrainedModel {
            meta,
            vs,
            net,
            precision: Precision::F32,
            prepared: false,
        })
    }

    pub fn spec(&self) -> &ModelSpec {
        &self.meta.spec
    }

    /// The responses this model predicts, in the order of its output blocks.
    pub fn responses(&self) -> Vec<Response> {
        if self.meta.responses.is_empty() {
            vec![self.meta.response]
        } else {
            self.meta.responses.clone()
        }
    }

    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    pub(crate) fn net(&self) -> &dyn NeuralOperator {
        self.net.as_ref()
    }

    pub(crate) fn net_mut(&mut self) -> &mut dyn NeuralOperator {
        self.net.as_mut()
    }

    /// Leading true response values the model needs per record (`deeponet-history`: its history; else 0).
    pub fn prefix_len(&self) -> usize {
        self.net.prefix_len()
    }

    /// Sets the arithmetic of later predictions (see `Precision`).
    pub fn set_precision(&mut self, precision: Precision) {
        self.precision = precision;
        if self.prepared {
            self.net.prepare_inference(precision);
        }
    }

    /// The inference form: what every prediction would rebuild from the weights (an FNO's spectral weight
    /// blocks and DFT bases, the trunk of DeepONet and W-DeepONet on their time grids) is built once,
    /// here. For a model that is only predicted with from now on, a checkpoint loaded for serving:
    /// weights changed later (an optimiser step) are not seen by predictions, while training's
    /// forward pass never uses this form.
    pub fn prepare_for_inference(&mut self) {
        self.net.prepare_inference(self.precision);
        self.prepared = true;
    }

    pub fn is_prepared(&self) -> bool {
        self.prepared
    }

    pub fn precision(&self) -> Precision {
        self.precision
    }

    /// Trainable parameter count.
    pub fn parameters(&self) -> i64 {
        self.meta.parameters
    }

    /// Physical units in and out, under no-grad. `eta`: `[n, nt]`; `ic`: `[n, 6]`, required exactly for
    /// the varying-IC form; `prefix`: `[n, prefix_len]` first response values of autoregressive kinds
    /// (default: x0 + v0 t from the ICs for surge/heave/pitch, else the training mean). Returns `[n, nt]`,
    /// or `[n, outputs * nt]` (one block of nt per response, in `responses()` order) for a
    /// multi-response model.
    pub fn predict_tensor(
        &self,
        eta: &Tensor,
        ic: Option<&Tensor>,
        prefix: Option<&Tensor>,
    ) -> Result<Tensor> {
        let io = self.meta.spec.io();
        let n = eta.size().first().copied().unwrap_or(0);
        check_shape("eta", eta, &[n, io.nt as i64])?;
        match (io.initial_conditions, ic) {
            (true, Some(ic)) => check_shape("initial conditions", ic, &[n, 6])?,
            (true, None) => {
                return Err(OperatorError::Shape {
                    what: "initial conditions".into(),
                    expected: format!(
                        "[{n}, 6] (this {} model takes varying initial conditions)",
                        self.meta.spec.kind()
                    ),
                    got: "none".into(),
                })
            }
            (false, _) => {}
        }
        let k = self.net.prefix_len() as i64;
        let prefix = match prefix {
            Some(p) => {
                check_shape("response prefix", p, &[n, k])?;
                Some(p.to_kind(Kind::Float))
            }
            None if k > 0 => Some(self.default_prefix(n, k, ic)),
            None => None,
        };
        let norm = &self.meta.normalizer;
        let eta_n = norm
            .eta
            .encode(&eta.to_kind(Kind::Float).unsqueeze(2))
            .squeeze_dim(2);
        let ic_n = if io.initial_conditions {
            ic.map(|c| norm.ic.encode(&c.to_kind(Kind::Float)))
        } else {
            None
        };
        let prefix_n = prefix.map(|p| norm.response.encode(&p.unsqueeze(2)).squeeze_dim(2));
        let inputs = Inputs {
            eta: &eta_n,
            ic: ic_n.as_ref(),
            prefix: prefix_n.as_ref(),
        };
        let out = if n == 0 {
            Tensor::zeros([0, (io.outputs * io.nt) as i64], (Kind::Float, Device::Cpu))
        } else {
            match parallel::parts(n, MIN_RECORDS_PER_THREAD) {
                1 => self.forward_chunked(&inputs, tch::get_num_threads().max(1)),
                parts => self.forward_split(&inputs, parts),
            }
        };
        Ok(norm.decode_response(&out))
    }

    /// Records a forward pass takes at prediction time, per libtorch thread (the network's
    /// `predict_chunk`, or `set_predict_chunk`'s override).
    pub fn predict_chunk(&self) -> i64 {
        parallel::predict_chunk(self.net.as_ref())
    }

    /// The forward passes of `inputs` (normalised, n > 0) on this thread under no-grad, a
    /// `predict_chunk` of records per libtorch thread a pass.
    fn forward_chunked(&self, inputs: &Inputs, threads: i32) -> Tensor {
        let chunk = self.predict_chunk() * i64::from(threads);
        forward_chunked(self.net.as_ref(), inputs, self.precision, chunk)
    }

    /// `forward_chunked` with the records split into `parts` contiguous blocks, each on a thread of its
    /// own running one libtorch thread (`parallel::blocks`): the same arithmetic per record.
    fn forward_split(&self, inputs: &Inputs, parts: i64) -> Tensor {
        let n = inputs.eta.size()[0];
        let shared = Shared((self.net.as_ref(), inputs));
        let precision = self.precision;
        let blocks = parallel::blocks(n, parts, |start, len| {
            let &(net, inputs) = shared.get();
            inputs.with_rows(start, len, |block| {
                forward_chunked(net, block, precision, parallel::predict_chunk(net))
            })
        });
        Tensor::cat(&blocks, 0)
    }

    fn default_prefix(&self, n: i64, k: i64, ic: Option<&Tensor>) -> Tensor {
        let slot = match self.meta.response {
            Response::Surge => Some(0),
            Response::Heave => Some(1),
            Response::Pitch => Some(2),
            Response::Tension => None,
        };
        match (ic, slot) {
            (Some(ic), Some(s)) if self.meta.spec.io().initial_conditions => {
                let dt = self.meta.dt_s;
                let t = Tensor::arange(k, (Kind::Float, Device::Cpu)) * dt;
                let x0 = ic.to_kind(Kind::Float).narrow(1, s, 1);
                let v0 = ic.to_kind(Kind::Float).narrow(1, s + 3, 1);
                x0 + v0 * t.unsqueeze(0)
            }
            _ => {
                let m: Vec<f32> = self.meta.prefix_mean.iter().map(|&v| v as f32).collect();
                let m = if m.len() == k as usize {
                    Tensor::from_slice(&m)
                } else {
                    Tensor::zeros([k], (Kind::Float, Device::Cpu))
                };
                m.unsqueeze(0).expand([n, k], false).contiguous()
            }
        }
    }

    /// Deep copies of every variable (the trainer's best-epoch snapshot).
    pub(crate) fn snapshot(&self) -> HashMap<String, Tensor> {
        tch::no_grad(|| {
            self.vs
                .variables()
                .into_iter()
                .map(|(k, v)| (k, v.copy()))
                .collect()
        })
    }

    pub(crate) fn restore(&mut self, snap: &HashMap<String, Tensor>) -> Result<()> {
        tch::no_grad(|| -> Result<()> {
            for (name, mut var) in self.vs.variables() {
                if let Some(src) = snap.get(&name) {
                    var.f_copy_(src)?;
                }
            }
            Ok(())
        })?;
        if self.prepared {
            self.net.prepare_inference(self.precision);
        }
        Ok(())
    }
}

fn io_err(path: &Path, source: std::io::Error) -> OperatorError {
    OperatorError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn ckpt_err(path: &Path, message: impl Into<String>) -> OperatorError {
    OperatorError::Checkpoint {
        path: path.display().to_string(),
        message: message.into(),
    }
}

/// Writes `dir/weights.safetensors` and `dir/model.json` (the directory is created if needed).
pub fn save_checkpoint(model: &TrainedModel, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    model.vs.save(dir.join(WEIGHTS))?;
    let json = serde_json::to_string_pretty(&model.meta)?;
    let meta_path = dir.join(META);
    std::fs::write(&meta_path, json).map_err(|e| io_err(&meta_path, e))
}

/// Rebuilds the exact model saved by `save_checkpoint`. Refuses a directory whose weights do not match
/// the network its spec describes (another kind, another size, a missing or extra tensor).
pub fn load_checkpoint(dir: &Path) -> Result<TrainedModel> {
    let meta_path = dir.join(META);
    let text = std::fs::read_to_string(&meta_path).map_err(|e| io_err(&meta_path, e))?;
    let meta: CheckpointMeta = serde_json::from_str(&text)
        .map_err(|e| ckpt_err(&meta_path, format!("not a seakeep model description: {e}")))?;
    if meta.format != FORMAT || meta.format_version != FORMAT_VERSION {
        return Err(ckpt_err(
            &meta_path,
            format!(
                "format {:?} version {} is not supported (expected {FORMAT:?} version {FORMAT_VERSION})",
                meta.format, meta.format_version
            ),
        ));
    }
    let outputs = meta.spec.io().outputs;
    let named = meta.responses.len().max(1);
    if named != outputs {
        return Err(ckpt_err(
            &meta_path,
            format!("the network predicts {outputs} responses but {named} are named"),
        ));
    }
    let mut model = TrainedModel::new(
        &meta.spec,
        meta.response,
        meta.normalizer.clone(),
        String::new(),
    )?;
    let weights_path = dir.join(WEIGHTS);
    if !weights_path.is_file() {
        return Err(ckpt_err(&weights_path, "weights file is missing"));
    }
    let stored: HashMap<String, Tensor> = Tensor::read_safetensors(&weights_path)
        .map_err(|e| ckpt_err(&weights_path, format!("unreadable safetensors: {e}")))?
        .into_iter()
        .collect();
    let expected = model.vs.variables();
    let kind = meta.spec.kind();
    for (name, var) in &expected {
        match stored.get(name) {
            None => {
                return Err(ckpt_err(
                    &weights_path,
                    format!("has no tensor {name:?} that a {kind} model built from model.json needs: the weights belong to another kind or configuration"),
                ))
            }
            Some(t) if t.size() != var.size() => {
                return Err(ckpt_err(
                    &weights_path,
                    format!(
                        "tensor {name:?} has shape {:?} but the {kind} model in model.json needs {:?}: the weights belong to another configuration",
                        t.size(),
                        var.size()
                    ),
                ))
            }
            Some(_) => {}
        }
    }
    if let Some(extra) = stored.keys().find(|k| !expected.contains_key(*k)) {
        return Err(ckpt_err(
            &weights_path,
            format!("holds tensor {extra:?} that a {kind} model does not have: the weights belong to another kind"),
        ));
    }
    tch::no_grad(|| -> Result<()> {
        for (name, mut var) in expected {
            var.f_copy_(&stored[&name].to_kind(var.kind()))?;
        }
        Ok(())
    })?;
    model.meta = meta;
    Ok(model)
}

/// `eta`: `[n * nt]` row-major physical records; `ic`: `[n * 6]` for the varying-IC form.
/// Returns the `[n * nt]` predicted response in physical units (`[n * outputs * nt]`, record by record
/// and response-major within a record, for a multi-response model).
pub fn predict(
    model: &TrainedModel,
    eta: &[f32],
    n: usize,
    ic: Option<&[f32]>,
) -> Result<Vec<f32>> {
    predict_with_prefix(model, eta, n, ic, None)
}

/// As `predict`, with the first `prefix_len` true response values of each record (`[n * prefix_len]`) for
/// the autoregressive `deeponet-history` kind, as the paper evaluates it.
pub fn predict_with_prefix(
    model: &TrainedModel,
    eta: &[f32],
    n: usize,
    ic: Option<&[f32]>,
    prefix: Option<&[f32]>,
) -> Result<Vec<f32>> {
    let nt = model.spec().io().nt;
    let shaped = |what: &str, v: &[f32], cols: usize| -> Result<Tensor> {
        if v.len() != n * cols {
            return Err(OperatorError::Shape {
                what: what.into(),
                expected: format!("{n} x {cols} = {} values", n * cols),
                got: format!("{} values", v.len()),
            });
        }
        Ok(Tensor::from_slice(v).view([n as i64, cols as i64]))
    };
    let eta = shaped("eta", eta, nt)?;
    let ic = ic.map(|v| shaped("initial conditions", v, 6)).transpose()?;
    let k = model.net.prefix_len();
    let prefix = prefix
        .map(|v| shaped("response prefix", v, k))
        .transpose()?;
    let out = model.predict_tensor(&eta, ic.as_ref(), prefix.as_ref())?;
    Ok(Vec::<f32>::try_from(out.contiguous().view([-1]))?)
}
