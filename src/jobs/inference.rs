//! Serving predictions: a small LRU cache of loaded checkpoints, and a bound on concurrent predictions
//! (each runs with `--threads` libtorch threads, under no-grad, on one of the server's long-lived
//! prediction threads, one per slot). When every slot is busy past a short wait the caller is told to
//! retry (429 at the API). A big batch also takes the slots that are free at that moment, one libtorch
//! thread each, so it uses the idle cores.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::sync::Semaphore;

use crate::operators::{self, TrainedModel};
use crate::store::artifacts::Artifacts;
use crate::store::models::ModelRow;

/// Models kept loaded; a paper FNO checkpoint is about 2 MB, a GRU about 1 MB.
const CACHE_CAPACITY: usize = 8;

/// Records from which a prediction borrows free slots as extra threads: below two forward passes'
/// worth (`operators::checkpoint`'s chunk of 16 records) a second thread has nothing to do.
const BIG_BATCH: usize = 32;

#[derive(Debug, Clone, thiserror::Error)]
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
    /// `[n, nt]` in the response's physical unit (`[n, outputs * nt]` for a multi-response model).
    pub values: Vec<f32>,
    pub seconds: f64,
}

type Loaded = Arc<Mutex<TrainedModel>>;

type Reply = tokio::sync::oneshot::Sender<Result<(Vec<f32>, f64), InferenceError>>;

/// Requests for one model waiting to be predicted together (see `predict_batched`).
#[derive(Default)]
struct Batcher {
    queue: Mutex<Vec<(PredictInput, Reply)>>,
    /// Held by the caller running a batch; the next holder runs whatever queued meanwhile.
    run: tokio::sync::Mutex<()>,
}

pub struct Inference {
    artifacts: Artifacts,
    threads: usize,
    slots: usize,
    permits: Arc<Semaphore>,
    wait: Duration,
    cache: Mutex<Vec<(String, Loaded)>>,
    batchers: Mutex<std::collections::HashMap<String, Arc<Batcher>>>,
    executor: Executor,
}

type Task = Box<dyn FnOnce() + Send>;

/// Long-lived prediction threads, one per slot, fed by one queue (as text-embeddings-inference keeps
/// its backend on threads of its own). Predictions stay off tokio's blocking pool, whose threads come
/// and go and also run file I/O; here the same few threads run every forward pass, and a caller holds
/// a slot's permit before it queues, so a task never waits for a thread.
struct Executor {
    queue: std::sync::mpsc::Sender<Task>,
}

impl Executor {
    fn start(threads: usize) -> Executor {
        let (tx, rx) = std::sync::mpsc::channel::<Task>();
        let rx = Arc::new(Mutex::new(rx));
        for i in 0..threads {
            let rx = rx.clone();
            std::thread::Builder::new()
                .name(format!("seakeep-predict-{i}"))
                .spawn(move || loop {
                    let task = rx.lock().unwrap_or_else(|e| e.into_inner()).recv();
                    match task {
                        // A panicking prediction answers its caller with an error (its reply is
                        // dropped) and leaves the thread serving.
                        Ok(task) => {
                            let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(task));
                        }
                        Err(_) => break,
                    }
                })
                .expect("spawning a prediction thread");
        }
        Executor { queue: tx }
    }

    async fn run<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, InferenceError> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        let task: Task = Box::new(move || {
            let _ = tx.send(f());
        });
        self.queue
            .send(task)
            .map_err(|_| InferenceError::Internal("the prediction threads are gone".into()))?;
        rx.await
            .map_err(|_| InferenceError::Internal("a prediction thread panicked".into()))
    }
}

impl Inference {
    pub fn new(artifacts: Artifacts, threads: usize, slots: usize, wait: Duration) -> Inference {
        let slots = slots.max(1);
        Inference {
            artifacts,
            threads: threads.max(1),
            slots,
            permits: Arc::new(Semaphore::new(slots)),
            wait,
            cache: Mutex::new(Vec::new()),
            batchers: Mutex::new(std::collections::HashMap::new()),
            executor: Executor::start(slots),
        }
    }

    /// As `predict`, but requests for the same model that arrive while one of its batches runs are
    /// predicted together in the next one (one forward pass of `[sum n, nt]`): many live streams of one
    /// platform cost a few batched passes, not one pass each. No timer: a lone request runs at once.
    pub async fn predict_batched(
        &self,
        row: &ModelRow,
        input: PredictInput,
    ) -> Result<Prediction, InferenceError> {
        Self::check(row, &input)?;
        let batcher = {
            let mut all = self.batchers.lock().unwrap_or_else(|e| e.into_inner());
            all.entry(row.id.clone()).or_default().clone()
        };
        let (tx, mut rx) = tokio::sync::oneshot::channel();
        batcher
            .queue
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push((input, tx));
        let turn = batcher.run.lock().await;
        if let Ok(done) = rx.try_recv() {
            drop(turn);
            return done.map(|(values, seconds)| Prediction { values, seconds });
        }
        let pending = std::mem::take(&mut *batcher.queue.lock().unwrap_or_else(|e| e.into_inner()));
        if pending.is_empty() {
            // Our request was taken by a batch whose caller went away before answering.
            return Err(InferenceError::Internal(
                "the batch holding this prediction was abandoned".into(),
            ));
        }
        let n: usize = pending.iter().map(|(i, _)| i.n).sum();
        let eta: Vec<f32> = pending
            .iter()
            .flat_map(|(i, _)| i.eta.iter().copied())
            .collect();
        let ic = row.varying_ic.then(|| {
            pending
                .iter()
                .flat_map(|(i, _)| i.ic.iter().flatten().copied())
                .collect::<Vec<f32>>()
        });
        let result = self
            .predict(
                row,
                PredictInput {
                    eta,
                    n,
                    ic,
                    prefix: None,
                },
            )
            .await;
        // values per record: nt for each output block (several for a multi-response model)
        let nt = row.nt as usize * row.outputs();
        let mut offset = 0;
        for (input, reply) in pending {
            let part = match &result {
                Ok(p) => Ok((
                    p.values[offset * nt..(offset + input.n) * nt].to_vec(),
                    p.seconds,
                )),
                Err(e) => Err(e.clone()),
            };
            offset += input.n;
            let _ = reply.send(part);
        }
        drop(turn);
        match rx.await {
            Ok(done) => done.map(|(values, seconds)| Prediction { values, seconds }),
            Err(_) => Err(InferenceError::Internal("batched prediction lost".into())),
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
                let dir = self
                    .artifacts
                    .local_dir(&row.checkpoint_path)
                    .await
                    .map_err(|e| {
                        InferenceError::Internal(format!("fetching the checkpoint: {e}"))
                    })?;
                // A served model's weights never change: its inference form is built once here.
                let loaded = tokio::task::spawn_blocking(move || {
                    operators::load_checkpoint(&dir).map(|mut m| {
                        m.prepare_for_inference();
                        m
                    })
                })
                .await
                .map_err(|e| InferenceError::Internal(e.to_string()))?
                .map_err(|e| InferenceError::Internal(format!("loading the checkpoint: {e}")))?;
                let loaded = Arc::new(Mutex::new(loaded));
                self.insert(&row.id, loaded.clone());
                loaded
            }
        };
        // Threads sized by the batch: one per slot that is free right now (each slot stands for a core),
        // never fewer than configured. A lone record keeps one thread: it is too small to split.
        let mut borrowed = Vec::new();
        if input.n >= BIG_BATCH {
            let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
            while self.threads.max(1 + borrowed.len()) < cores.min(input.n / (BIG_BATCH / 2)) {
                match self.permits.clone().try_acquire_owned() {
                    Ok(p) => borrowed.push(p),
                    Err(_) => break,
                }
            }
        }
        let threads = self.threads.max(1 + borrowed.len());
        let work = move || {
            let _permits = (permit, borrowed);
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
        };
        let result = self.executor.run(work).await?;
        let (values, seconds) = result;
        let values = values.map_err(|e| match e {
            operators::OperatorError::Shape { .. } => InferenceError::Invalid(e.to_string()),
            other => InferenceError::Internal(other.to_string()),
        })?;
        metrics::histogram!("seakeep_prediction_seconds").record(seconds);
        Ok(Prediction { values, seconds })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn prediction_threads_are_long_lived_and_survive_a_panic() {
        let executor = Executor::start(2);
        let name = || {
            std::thread::current()
                .name()
                .unwrap_or_default()
                .to_string()
        };
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..20 {
            seen.insert(executor.run(name).await.unwrap());
        }
        // the same named threads run every task
        assert!(!seen.is_empty() && seen.len() <= 2, "{seen:?}");
        assert!(seen.iter().all(|n| n.starts_with("seakeep-predict-")));
        let failed = executor
            .run(|| -> usize { panic!("a failing forward pass") })
            .await;
        assert!(matches!(failed, Err(InferenceError::Internal(_))));
        // both threads still serve: two tasks that each wait for the other finish
        let barrier = Arc::new(std::sync::Barrier::new(2));
        let (a, b) = (barrier.clone(), barrier);
        let (x, y) = tokio::join!(
            executor.run(move || a.wait().is_leader()),
            executor.run(move || b.wait().is_leader())
        );
        assert_ne!(x.unwrap(), y.unwrap());
    }
}
