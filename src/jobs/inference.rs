//! Serving predictions: a small LRU cache of loaded checkpoints, and a bound on concurrent predictions
//! (each runs on the blocking pool with `--threads` libtorch threads, under no-grad). When every slot
//! is busy past a short wait the caller is told to retry (429 at the API).

use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::Semaphore;

use crate::operators::{self, TrainedModel};
use crate::store::models::ModelRow;

/// Models kept loaded; a paper FNO checkpoint is about 2 MB, a GRU about 1 MB.
const CACHE_CAPACITY: usize = 8;

#[derive(Debug, thiserror::Error)]
pub enum InferenceError {
    #[error("all {0} prediction slots are busy")]
    Overloaded(usize),
    #[error("{0}")]
    Invalid(String),
    #[error("{0}")]
    Internal(String),
}

/// One prediction request: `n` records of `eta` (row-major `[n, nt]`), initial conditions `[n, 6]` for
/// varying-IC models, and for `deeponet-history` optionally the first response values `[n, n_h]`.
#[derive(Debug, Clone)]
pub struct PredictInput {
    pub eta: Vec<f32>,
    pub n: usize,
    pub ic: Option<Vec<f32>>,
    pub prefix: Option<Vec<f32>>,
}

pub struct Prediction {
    /// `[n, nt]` in the response's physical unit.
    pub values: Vec<f32>,
    pub seconds: f64,
}

type Loaded = Arc<Mutex<TrainedModel>>;

pub struct Inference {
    data_dir: PathBuf,
    threads: usize,
    slots: usize,
    permits: Arc<Semaphore>,
    wait: Duration,
    cache: Mutex<Vec<(String, Loaded)>>,
}

impl Inference {
    pub fn new(data_dir: PathBuf, threads: usize, slots: usize, wait: Duration) -> Inference {
        let slots = slots.max(1);
        Inference {
            data_dir,
            threads: threads.max(1),
            slots,
            permits: Arc::new(Semaphore::new(slots)),
            wait,
            cache: Mutex::new(Vec::new()),
        }
    }

    /// Drops a deleted model from the cache.
    pub fn evict(&self, model_id: &str) {
        self.cache
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|(id, _)| id != model_id);
    }

    fn cached(&self, model_id: &str) -> Option<Loaded> {
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        let pos = cache.iter().position(|(id, _)| id == model_id)?;
        let entry = cache.remove(pos);
        let model = entry.1.clone();
        cache.push(entry);
        Some(model)
    }

    fn insert(&self, model_id: &str, model: Loaded) {
        let mut cache = self.cache.lock().unwrap_or_else(|e| e.into_inner());
        cache.retain(|(id, _)| id != model_id);
        if cache.len() >= CACHE_CAPACITY {
            cache.remove(0);
        }
        cache.push((model_id.to_string(), model));
    }

    /// Checks the input against the model's record shape before any work.
    pub fn check(row: &ModelRow, input: &PredictInput) -> Result<(), InferenceError> {
        let nt = row.nt as usize;
        if input.n == 0 {
            return Err(InferenceError::Invalid("no records given".into()));
        }
        if input.eta.len() != input.n * nt {
            return Err(InferenceError::Invalid(format!(
                "eta must hold {} records of {nt} points ({} values); got {} values",
                input.n,
                input.n * nt,
                input.eta.len()
            )));
        }
        if let Some(i) = input.eta.iter().position(|v| !v.is_finite()) {
            return Err(InferenceError::Invalid(format!(
                "eta of record {} has a non-finite value at point {}",
                i / nt,
                i % nt
            )));
        }
        match (&input.ic, row.varying_ic) {
            (None, true) => {
                return Err(InferenceError::Invalid(
                    "this model was trained with varying initial conditions: give ic, 6 values per record \
                     (surge m, heave m, pitch deg, then their rates)"
                        .into(),
                ))
            }
            (Some(_), false) => {
                return Err(InferenceError::Invalid(
                    "this model was trained from rest (zero initial conditions): omit ic".into(),
                ))
            }
            (Some(ic), true) => {
                if ic.len() != input.n * 6 {
                    return Err(InferenceError::Invalid(format!(
                        "ic must hold 6 values per record ({} values); got {}",
                        input.n * 6,
                        ic.len()
                    )));
                }
                if ic.iter().any(|v| !v.is_finite()) {
                    return Err(InferenceError::Invalid("ic has a non-finite value".into()));
                }
            }
            (None, false) => {}
        }
        Ok(())
    }

    /// Predicts with the model of `row`, loading it if needed.
    pub async fn predict(
        &self,
        row: &ModelRow,
        input: PredictInput,
    ) -> Result<Prediction, InferenceError> {
        Self::check(row, &input)?;
        let permit =
            match tokio::time::timeout(self.wait, self.permits.clone().acquire_owned()).await {
                Ok(Ok(p)) => p,
                _ => return Err(InferenceError::Overloaded(self.slots)),
            };
        let model = match self.cached(&row.id) {
            Some(m) => m,
            None => {
                let dir = self.data_dir.join(&row.checkpoint_path);
                let loaded = tokio::task::spawn_blocking(move || operators::load_checkpoint(&dir))
                    .await
                    .map_err(|e| InferenceError::Internal(e.to_string()))?
                    .map_err(|e| {
                        InferenceError::Internal(format!("loading the checkpoint: {e}"))
                    })?;
                let loaded = Arc::new(Mutex::new(loaded));
                self.insert(&row.id, loaded.clone());
                loaded
            }
        };
        let threads = self.threads;
        let result = tokio::task::spawn_blocking(move || {
            let _permit = permit;
            tch::set_num_threads(threads as i32);
            let started = Instant::now();
            let model = model.lock().unwrap_or_else(|e| e.into_inner());
            let values = operators::predict_with_prefix(
                &model,
                &input.eta,
                input.n,
                input.ic.as_deref(),
                input.prefix.as_deref(),
            );
            (values, started.elapsed().as_secs_f64())
        })
        .await
        .map_err(|e| InferenceError::Internal(e.to_string()))?;
        let (values, seconds) = result;
        let values = values.map_err(|e| match e {
            operators::OperatorError::Shape { .. } => InferenceError::Invalid(e.to_string()),
            other => InferenceError::Internal(other.to_string()),
        })?;
        metrics::histogram!("seakeep_prediction_seconds").record(seconds);
        Ok(Prediction { values, seconds })
    }
}
