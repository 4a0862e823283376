//! The one state shared by every handler.

use std::sync::Arc;
use std::time::Instant;

use crate::config::ServeConfig;
use crate::jobs::inference::Inference;
use crate::jobs::WorkerWaker;
use crate::store::Store;

#[derive(Clone)]
pub struct AppState {
    pub store: Store,
    pub config: Arc<ServeConfig>,
    pub started: Instant,
    /// Wakes idle workers after a job is enqueued.
    pub workers: WorkerWaker,
    /// Loaded models and the bound on concurrent predictions.
    pub inference: Arc<Inference>,
}
