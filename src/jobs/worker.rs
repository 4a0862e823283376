//! The worker pool: `--workers` OS threads (never the async runtime's) that claim jobs from the store,
//! run them with `--threads` libtorch threads each, renew their lease from a heartbeat task, and turn a
//! cancel request or a lost lease into a flag the job checks between batches.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use serde_json::Value;
use tokio::runtime::Handle;

use crate::store::jobs::{JobRow, Lease, CANCELLED, FAILED, SUCCEEDED};
use crate::store::Store;

/// How long a claimed job stays ours without a heartbeat. A killed server's jobs are requeued at the
/// next start at once (the data-directory lock proves their owner is gone); this bounds the wait only if
/// another process took over.
pub const LEASE_MS: i64 = 30_000;
const HEARTBEAT: Duration = Duration::from_secs(5);
const IDLE_POLL: Duration = Duration::from_secs(2);

/// What a job's code sees: the job, the store (through the runtime handle), and the stop flags.
pub struct JobContext {
    pub job: JobRow,
    pub store: Store,
    pub owner: String,
    pub runtime: Handle,
    /// libtorch threads this worker uses.
    pub threads: usize,
    /// How often a training job saves its resumable state (at epoch boundaries).
    pub resume_interval: Duration,
    /// Set when the job should stop at its next batch boundary: cancel requested, lease lost, or the
    /// server shutting down. `stop_reason` says which.
    pub stop: Arc<AtomicBool>,
    stop_reason: Arc<Mutex<Option<StopReason>>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    Cancelled,
    LeaseLost,
    Shutdown,
}

impl JobContext {
    pub fn block_on<F: std::future::Future>(&self, f: F) -> F::Output {
        self.runtime.block_on(f)
    }

    pub fn stop_reason(&self) -> Option<StopReason> {
        *self.stop_reason.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn request_stop(&self, reason: StopReason) {
        request_stop(&self.stop, &self.stop_reason, reason);
    }

    /// Records progress; a lost lease turns into a stop.
    pub fn progress(&self, fraction: f64, message: &str, event: Option<&Value>) {
        match self.block_on(self.store.report_progress(
            &self.job.id,
            &self.owner,
            fraction,
            message,
            event,
        )) {
            Ok(true) => {}
            Ok(false) => self.request_stop(StopReason::LeaseLost),
            Err(e) => tracing::warn!(job = %self.job.id, "cannot record progress: {e}"),
        }
    }
}

fn request_stop(stop: &AtomicBool, reason_slot: &Mutex<Option<StopReason>>, reason: StopReason) {
    let mut slot = reason_slot.lock().unwrap_or_else(|e| e.into_inner());
    if slot.is_none() {
        *slot = Some(reason);
    }
    stop.store(true, Ordering::SeqCst);
}

/// How a job ended, as its code reports it.
pub enum JobOutcome {
    Succeeded(Value),
    Failed(String),
    /// Stopped on request (cancel, shutdown, lost lease); the worker decides the final state.
    Stopped,
}

/// Runs one job to its end. The jobs of each kind live in their own module.
pub type Executor = dyn Fn(&JobContext) -> JobOutcome + Send + Sync;

/// A running job's stop flag and the reason it was raised.
type StopSlot = (Arc<AtomicBool>, Arc<Mutex<Option<StopReason>>>);

#[derive(Default)]
struct Wake {
    pending: Mutex<bool>,
    cond: Condvar,
}

/// The running pool; `wake()` after enqueuing, `shutdown()` to stop.
pub struct Workers {
    shutdown: Arc<AtomicBool>,
    wake: Arc<Wake>,
    running: Arc<Mutex<Vec<StopSlot>>>,
    handles: Vec<JoinHandle<()>>,
}

#[derive(Clone)]
pub struct WorkerWaker(Arc<Wake>);

impl WorkerWaker {
    pub fn wake(&self) {
        let mut pending = self.0.pending.lock().unwrap_or_else(|e| e.into_inner());
        *pending = true;
        self.0.cond.notify_all();
    }
}

impl Workers {
    pub fn start(
        count: usize,
        threads: usize,
        resume_interval: Duration,
        store: Store,
        runtime: Handle,
        executor: Arc<Executor>,
    ) -> Workers {
        let shutdown = Arc::new(AtomicBool::new(false));
        let wake = Arc::new(Wake::default());
        let running = Arc::new(Mutex::new(Vec::new()));
        let instance = uuid::Uuid::new_v4().simple().to_string();
        let handles = (0..count)
            .filter_map(|i| {
                let owner = format!("{}-{i}", &instance[..12]);
                let (shutdown, wake, running) = (shutdown.clone(), wake.clone(), running.clone());
                let (store, runtime, executor) = (store.clone(), runtime.clone(), executor.clone());
                std::thread::Builder::new()
                    .name(format!("seakeep-worker-{i}"))
                    .spawn(move || {
                        // libtorch's intra-op thread count is per OS thread (OpenMP): set it here.
                        tch::set_num_threads(threads as i32);
                        worker_loop(
                            &owner,
                            (threads, resume_interval),
                            &store,
                            &runtime,
                            &*executor,
                            &shutdown,
                            &wake,
                            &running,
                        )
                    })
                    .map_err(|e| tracing::error!("cannot start worker thread {i}: {e}"))
                    .ok()
            })
            .collect();
        Workers {
            shutdown,
            wake,
            running,
            handles,
        }
    }

    pub fn waker(&self) -> WorkerWaker {
        WorkerWaker(self.wake.clone())
    }

    /// Asks running jobs to stop at their next batch and waits for the threads; stopped jobs go back to
    /// the queue and resume at the next start.
    pub fn shutdown(self) {
        self.shutdown.store(true, Ordering::SeqCst);
        for (stop, reason) in self
            .running
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
        {
            request_stop(stop, reason, StopReason::Shutdown);
        }
        self.waker().wake();
        for h in self.handles {
            let _ = h.join();
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn worker_loop(
    owner: &str,
    (threads, resume_interval): (usize, Duration),
    store: &Store,
    runtime: &Handle,
    executor: &Executor,
    shutdown: &AtomicBool,
    wake: &Wake,
    running: &Mutex<Vec<StopSlot>>,
) {
    while !shutdown.load(Ordering::SeqCst) {
        let claimed = runtime.block_on(store.claim_job(owner, LEASE_MS));
        let job = match claimed {
            Ok(Some(job)) => job,
            Ok(None) => {
                let pending = wake.pending.lock().unwrap_or_else(|e| e.into_inner());
                let (mut pending, _) = wake
                    .cond
                    .wait_timeout_while(pending, IDLE_POLL, |p| !*p)
                    .unwrap_or_else(|e| e.into_inner());
                *pending = false;
                continue;
            }
            Err(e) => {
                tracing::error!("cannot claim a job: {e}");
                std::thread::sleep(IDLE_POLL);
                continue;
            }
        };
        let stop = Arc::new(AtomicBool::new(false));
        let stop_reason = Arc::new(Mutex::new(None));
        running
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push((stop.clone(), stop_reason.clone()));
        if shutdown.load(Ordering::SeqCst) {
            request_stop(&stop, &stop_reason, StopReason::Shutdown);
        }
        let ctx = JobContext {
            job,
            store: store.clone(),
            owner: owner.to_string(),
            runtime: runtime.clone(),
            threads,
            resume_interval,
            stop: stop.clone(),
            stop_reason: stop_reason.clone(),
        };
        run_one(&ctx, executor);
        running
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|(s, _)| !Arc::ptr_eq(s, &stop));
    }
}

fn run_one(ctx: &JobContext, executor: &Executor) {
    let job_id = ctx.job.id.clone();
    tracing::info!(job = %job_id, kind = %ctx.job.kind, attempt = ctx.job.attempts, "job started");
    let heartbeat = {
        let (store, id, owner) = (ctx.store.clone(), job_id.clone(), ctx.owner.clone());
        let (stop, reason) = (ctx.stop.clone(), ctx.stop_reason.clone());
        ctx.runtime.spawn(async move {
            loop {
                tokio::time::sleep(HEARTBEAT).await;
                match store.renew_lease(&id, &owner, LEASE_MS).await {
                    Ok(Lease::Held {
                        cancel_requested: true,
                    }) => request_stop(&stop, &reason, StopReason::Cancelled),
                    Ok(Lease::Held { .. }) => {}
                    Ok(Lease::Lost) => {
                        request_stop(&stop, &reason, StopReason::LeaseLost);
                        break;
                    }
                    Err(e) => tracing::warn!(job = %id, "lease renewal failed: {e}"),
                }
            }
        })
    };
    // A cancel asked for before the claim is honoured before any work.
    if let Ok(Lease::Held {
        cancel_requested: true,
    }) = ctx.block_on(ctx.store.renew_lease(&job_id, &ctx.owner, LEASE_MS))
    {
        ctx.request_stop(StopReason::Cancelled);
    }
    let started = std::time::Instant::now();
    let outcome = match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| executor(ctx))) {
        Ok(outcome) => outcome,
        Err(panic) => {
            let what = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            tracing::error!(job = %job_id, "job panicked: {what}");
            JobOutcome::Failed(format!("internal error while running the job: {what}"))
        }
    };
    heartbeat.abort();
    let store = &ctx.store;
    let written = match outcome {
        JobOutcome::Succeeded(result) => {
            ctx.block_on(store.finish_job(&job_id, &ctx.owner, SUCCEEDED, Some(&result), None))
        }
        JobOutcome::Failed(error) => {
            ctx.block_on(store.finish_job(&job_id, &ctx.owner, FAILED, None, Some(&error)))
        }
        JobOutcome::Stopped => match ctx.stop_reason() {
            Some(StopReason::Shutdown) => ctx.block_on(store.release_job(&job_id, &ctx.owner)),
            Some(StopReason::LeaseLost) => Ok(false),
            _ => ctx.block_on(store.finish_job(&job_id, &ctx.owner, CANCELLED, None, None)),
        },
    };
    match written {
        Ok(true) => {
            tracing::info!(job = %job_id, seconds = started.elapsed().as_secs_f64(), "job ended")
        }
        Ok(false) => {
            tracing::warn!(job = %job_id, "job ended after its lease was lost; result discarded")
        }
        Err(e) => tracing::error!(job = %job_id, "cannot record the end of the job: {e}"),
    }
}
