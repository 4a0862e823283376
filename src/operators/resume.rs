//! Resumable training: the trainer's state at an epoch boundary (current and best weights, the
//! self-adaptive weights, epoch, iteration, best score, history), written crash-consistently so that a
//! killed process resumes from the last saved epoch instead of from scratch.
//!
//! Files in the state directory: `current-<epoch>.safetensors`, `best-<epoch>.safetensors`, optionally
//! `lambda-<epoch>.safetensors`, and `state.json`, written last by rename, naming the epoch. A crash at any
//! point leaves either the previous state or the new one. The batch order is replayed from the seed, so
//! a resumed run sees the same batches it would have seen; Adam's moment estimates are not exposed by
//! libtorch's optimiser and restart from zero (a warm restart of the optimiser, not of the weights).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use tch::Tensor;

use super::spec::ModelSpec;
use super::trainer::{EpochProgress, TrainOptions};
use super::{OperatorError, Result};

const FORMAT: &str = "seakeep-train-state";
const STATE: &str = "state.json";

/// Where and how often the trainer saves its state.
#[derive(Debug, Clone)]
pub struct ResumeConfig {
    pub dir: PathBuf,
    /// Save at the first epoch boundary after this much time since the last save.
    pub interval: Duration,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct StateMeta {
    format: String,
    spec: ModelSpec,
    options: TrainOptions,
    dataset_fingerprint: String,
    epoch: usize,
    iteration: usize,
    best_score: f64,
    best_epoch: usize,
    history: Vec<EpochProgress>,
    has_lambda: bool,
}

/// A state read back from disk.
pub(crate) struct Saved {
    pub epoch: usize,
    pub iteration: usize,
    pub best_score: f64,
    pub best_epoch: usize,
    pub history: Vec<EpochProgress>,
    pub current: HashMap<String, Tensor>,
    pub best: HashMap<String, Tensor>,
    pub lambda: Option<Tensor>,
}

fn io(path: &Path, source: std::io::Error) -> OperatorError {
    OperatorError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn read_map(path: &Path) -> Result<HashMap<String, Tensor>> {
    Ok(Tensor::read_safetensors(path)?.into_iter().collect())
}

/// The saved state in `dir`, if there is one for this very training (same spec, options and data).
pub(crate) fn load(
    dir: &Path,
    spec: &ModelSpec,
    options: &TrainOptions,
    fingerprint: &str,
) -> Result<Option<Saved>> {
    let path = dir.join(STATE);
    let text = match std::fs::read_to_string(&path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(io(&path, e)),
    };
    let meta: StateMeta = match serde_json::from_str(&text) {
        Ok(m) => m,
        Err(_) => return Ok(None),
    };
    // The thread count does not change the training; everything else must match.
    let same_options = TrainOptions {
        threads: options.threads,
        ..meta.options.clone()
    } == *options;
    if meta.format != FORMAT
        || meta.spec != *spec
        || !same_options
        || meta.dataset_fingerprint != fingerprint
    {
        return Ok(None);
    }
    let e = meta.epoch;
    Ok(Some(Saved {
        epoch: e,
        iteration: meta.iteration,
        best_score: meta.best_score,
        best_epoch: meta.best_epoch,
        history: meta.history,
        current: read_map(&dir.join(format!("current-{e}.safetensors")))?,
        best: read_map(&dir.join(format!("best-{e}.safetensors")))?,
        lambda: if meta.has_lambda {
            read_map(&dir.join(format!("lambda-{e}.safetensors")))?.remove("lambda")
        } else {
            None
        },
    }))
}

pub(crate) struct ToSave<'a> {
    pub spec: &'a ModelSpec,
    pub options: &'a TrainOptions,
    pub fingerprint: &'a str,
    pub epoch: usize,
    pub iteration: usize,
    pub best_score: f64,
    pub best_epoch: usize,
    pub history: &'a [EpochProgress],
    pub current: &'a HashMap<String, Tensor>,
    pub best: &'a HashMap<String, Tensor>,
    pub lambda: Option<&'a Tensor>,
}

fn write_map(path: &Path, map: &HashMap<String, Tensor>) -> Result<()> {
    let mut named: Vec<(&str, &Tensor)> = map.iter().map(|(k, v)| (k.as_str(), v)).collect();
    named.sort_by_key(|(k, _)| *k);
    Tensor::write_safetensors(&named, path)?;
    Ok(())
}

/// Writes the state for `s.epoch`, then removes the files of earlier epochs.
pub(crate) fn save(dir: &Path, s: &ToSave) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
    let e = s.epoch;
    write_map(&dir.join(format!("current-{e}.safetensors")), s.current)?;
    write_map(&dir.join(format!("best-{e}.safetensors")), s.best)?;
    if let Some(l) = s.lambda {
        Tensor::write_safetensors(
            &[("lambda", l)],
            dir.join(format!("lambda-{e}.safetensors")),
        )?;
    }
    let meta = StateMeta {
        format: FORMAT.into(),
        spec: s.spec.clone(),
        options: s.options.clone(),
        dataset_fingerprint: s.fingerprint.to_string(),
        epoch: e,
        iteration: s.iteration,
        best_score: s.best_score,
        best_epoch: s.best_epoch,
        history: s.history.to_vec(),
        has_lambda: s.lambda.is_some(),
    };
    let tmp = dir.join(format!("{STATE}.tmp"));
    let json = serde_json::to_vec(&meta)?;
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&tmp).map_err(|err| io(&tmp, err))?;
        f.write_all(&json).map_err(|err| io(&tmp, err))?;
        f.sync_all().map_err(|err| io(&tmp, err))?;
    }
    std::fs::rename(&tmp, dir.join(STATE)).map_err(|err| io(dir, err))?;
    // Earlier epochs' files are no longer referenced.
    if let Ok(rd) = std::fs::read_dir(dir) {
        for entry in rd.flatten() {
            let name = entry.file_name().to_string_lossy().to_string();
            let stale = ["current-", "best-", "lambda-"].iter().any(|p| {
                name.strip_prefix(p)
                    .and_then(|r| r.strip_suffix(".safetensors"))
                    .and_then(|n| n.parse::<usize>().ok())
                    .is_some_and(|n| n != e)
            });
            if stale {
                let _ = std::fs::remove_file(entry.path());
            }
        }
    }
    Ok(())
}
