//! The worker pool: `--workers` OS threads (never the async runtime's) that claim jobs from the store,
//! run them with `--threads` libtorch threads each, renew their lease from a heartbeat task, and turn a
//! cancel request or a lost lease into a flag the job checks between batches.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

use serde_json::Value;
use tokio::runtime::Handle;

use crate::store::jobs::{JobRow, JobState, Lease};
use crate::store::Store;

/// How long a claimed job stays ours without a heartbeat (the default of `--lease-s`). On SQLite a
/// killed server's jobs are requeued at the next start at once (the data-directory lock proves their
/// owner is gone); on a shared Postgres store another node's reaper requeues them once this has passed.
pub const LEASE_MS: i64 = 30_000;
/// Heartbeats per lease: a lease survives five missed renewals in a row.
const HEARTBEATS_PER_LEASE: i64 = 6;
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
    job_timeout: Option<Duration>,
    lease_ms: i64,
    heartbeat: Duration,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    Cancelled,
    LeaseLost,
    Shutdown,
    /// The job ran past `--job-timeout-s`: it fails, and its partial files go.
    TimedOut,
}

impl StopReason {
    /// Whether the job will run again (so its resumable state must be kept).
    pub fn resumes(self) -> bool {
        matches!(self, StopReason::Shutdown | StopReason::LeaseLost)
    }
}

/// How every worker of the pool runs its jobs.
#[derive(Debug, Clone, Copy)]
pub struct WorkerSettings {
    /// libtorch threads per worker.
    pub threads: usize,
    /// How often a training job saves its resumable state.
    pub resume_interval: Duration,
    /// Wall-clock limit of a job from its first start; `None` for no limit.
    pub job_timeout: Option<Duration>,
    /// Lease length in milliseconds (`LEASE_MS` unless configured).
    pub lease_ms: i64,
}

impl WorkerSettings {
    fn heartbeat(&self) -> Duration {
        Duration::from_millis((self.lease_ms / HEARTBEATS_PER_LEASE).max(100) as u64)
    }
}

/// On a shared store, requeues the jobs of workers that stopped renewing their leases (a machine
/// that died, a process killed), every half lease, on every node: whichever reaper comes first takes
/// an expired job; the others skip it.
pub fn spawn_reaper(store: Store, lease_ms: i64) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let mut every =
            tokio::time::interval(Duration::from_millis((lease_ms / 2).max(100) as u64));
        loop {
            every.tick().await;
            match store.reap_expired_leases().await {
                Ok(r) if r != Default::default() => tracing::warn!(
                    requeued = r.requeued,
                    failed = r.failed,
                    "jobs of workers that stopped renewing their leases recovered"
                ),
                Ok(_) => {}
                Err(e) => tracing::warn!("lease reaper: {e}"),
            }
        }
    })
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

/// A running job's id, its stop flag and the reason it was raised.
type StopSlot = (String, Arc<AtomicBool>, Arc<Mutex<Option<StopReason>>>);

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

/// What the HTTP layer holds of the pool: wake idle workers, stop a job running here.
#[derive(Clone)]
pub struct WorkerWaker {
    wake: Arc<Wake>,
    running: Arc<Mutex<Vec<StopSlot>>>,
}

impl WorkerWaker {
    pub fn wake(&self) {
        let mut pending = self.wake.pending.lock().unwrap_or_else(|e| e.into_inner());
        *pending = true;
        self.wake.cond.notify_all();
    }

    /// Raises the stop flag of job `id` if a worker of this server runs it, so a cancel takes effect at
    /// the job's next batch instead of at its next lease renewal. The store's `cancel_requested` stays the
    /// record (and reaches a job another process runs at its heartbeat). Returns whether it was running here.
    pub fn stop_running(&self, id: &str) -> bool {
        let running = self.running.lock().unwrap_or_else(|e| e.into_inner());
        let mut found = false;
        for (job, stop, reason) in running.iter().filter(|(job, _, _)| job == id) {
            tracing::info!(job = %job, "cancel: stopping the running job at its next batch");
            request_stop(stop, reason, StopReason::Cancelled);
            found = true;
        }
        found
    }
}

impl Workers {
    pub fn start(
        count: usize,
        settings: WorkerSettings,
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
                // The process id in the lease owner says which process holds a job, on whichever machine.
                let owner = format!("{}-{}-{i}", std::process::id(), &instance[..8]);
                let (shutdown, wake, running) = (shutdown.clone(), wake.clone(), running.clone());
                let (store, runtime, executor) = (store.clone(), runtime.clone(), executor.clone());
                std::thread::Builder::new()
                    .name(format!("seakeep-worker-{i}"))
                    .spawn(move || {
                        // libtorch's intra-op thread count is per OS thread (OpenMP): set it here.
                        tch::set_num_threads(settings.threads as i32);
                        worker_loop(
                            &owner, settings, &store, &runtime, &*executor, &shutdown, &wake,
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
        WorkerWaker {
            wake: self.wake.clone(),
            running: self.running.clone(),
        }
    }

    /// Asks running jobs to stop at their next batch and waits for the threads; stopped jobs go back to
    /// the queue and resume at the next start.
    pub fn shutdown(self) {
        self.shutdown.store(true, Ordering::SeqCst);
        for (_, stop, reason) in self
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
    settings: WorkerSettings,
    store: &Store,
    runtime: &Handle,
    executor: &Executor,
    shutdown: &AtomicBool,
    wake: &Wake,
    running: &Mutex<Vec<StopSlot>>,
) {
    while !shutdown.load(Ordering::SeqCst) {
        let claimed = runtime.block_on(store.claim_job(owner, settings.lease_ms));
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
        running.lock().unwrap_or_else(|e| e.into_inner()).push((
            job.id.clone(),
            stop.clone(),
            stop_reason.clone(),
        ));
        if shutdown.load(Ordering::SeqCst) {
            request_stop(&stop, &stop_reason, StopReason::Shutdown);
        }
        // The job writes through a handle fenced by this claim: after a lost lease it cannot write.
        let fenced = store.fenced(&job.id, owner, job.attempts);
        let ctx = JobContext {
            job,
            store: fenced,
            owner: owner.to_string(),
            runtime: runtime.clone(),
            threads: settings.threads,
            resume_interval: settings.resume_interval,
            stop: stop.clone(),
            stop_reason: stop_reason.clone(),
            job_timeout: settings.job_timeout,
            lease_ms: settings.lease_ms,
            heartbeat: settings.heartbeat(),
        };
        run_one(&ctx, executor);
        running
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .retain(|(_, s, _)| !Arc::ptr_eq(s, &stop));
    }
}

fn run_one(ctx: &JobContext, executor: &Executor) {
    let job_id = ctx.job.id.clone();
    tracing::info!(job = %job_id, kind = %ctx.job.kind, attempt = ctx.job.attempts, "job started");
    let heartbeat = {
        let (store, id, owner) = (ctx.store.clone(), job_id.clone(), ctx.owner.clone());
        let (stop, reason) = (ctx.stop.clone(), ctx.stop_reason.clone());
        let (lease_ms, every) = (ctx.lease_ms, ctx.heartbeat);
        ctx.runtime.spawn(async move {
            let mut renewed = std::time::Instant::now();
            loop {
                tokio::time::sleep(every).await;
                match store.renew_lease(&id, &owner, lease_ms).await {
                    Ok(Lease::Held {
                        cancel_requested: true,
                    }) => request_stop(&stop, &reason, StopReason::Cancelled),
                    Ok(Lease::Held { .. }) => {}
                    Ok(Lease::Lost) => {
                        request_stop(&stop, &reason, StopReason::LeaseLost);
                        break;
                    }
                    // Unable to renew for a whole lease (database unreachable): another node may own
                    // the job by now. Stop it and heartbeat no more; the fenced store refuses its
                    // writes meanwhile, and the worker goes back to claiming (and retrying) afterwards.
                    Err(e) if renewed.elapsed().as_millis() as i64 >= lease_ms => {
                        tracing::error!(job = %id, "lease not renewed for a whole lease ({e}); stopping the job");
                        request_stop(&stop, &reason, StopReason::LeaseLost);
                        break;
                    }
                    Err(e) => {
                        tracing::warn!(job = %id, "lease renewal failed: {e}");
                        continue;
                    }
                }
                renewed = std::time::Instant::now();
            }
        })
    };
    // The time-out counts from the job's first start, so a crash loop or restart does not reset it.
    let deadline = ctx.job_timeout.map(|limit| {
        let first_start = ctx
            .job
            .started_at
            .as_deref()
            .and_then(|t| chrono::DateTime::parse_from_rfc3339(t).ok())
            .map(|t| t.with_timezone(&chrono::Utc))
            .unwrap_or_else(chrono::Utc::now);
        let ran = (chrono::Utc::now() - first_start)
            .to_std()
            .unwrap_or_default();
        let (stop, reason) = (ctx.stop.clone(), ctx.stop_reason.clone());
        let left = limit.saturating_sub(ran);
        ctx.runtime.spawn(async move {
            tokio::time::sleep(left).await;
            request_stop(&stop, &reason, StopReason::TimedOut);
        })
    });
    // A cancel asked for before the claim is honoured before any work.
    if let Ok(Lease::Held {
        cancel_requested: true,
    }) = ctx.block_on(ctx.store.renew_lease(&job_id, &ctx.owner, ctx.lease_ms))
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
    if let Some(d) = deadline {
        d.abort();
    }
    let store = &ctx.store;
    let written = match outcome {
        JobOutcome::Succeeded(result) => ctx.block_on(store.finish_job(
            &job_id,
            &ctx.owner,
            JobState::Succeeded,
            Some(&result),
            None,
        )),
        JobOutcome::Failed(error) => ctx.block_on(store.finish_job(
            &job_id,
            &ctx.owner,
            JobState::Failed,
            None,
            Some(&error),
        )),
        JobOutcome::Stopped => match ctx.stop_reason() {
            Some(StopReason::Shutdown) => ctx.block_on(store.release_job(&job_id, &ctx.owner)),
            Some(StopReason::LeaseLost) => Ok(false),
            Some(StopReason::TimedOut) => {
                let limit = ctx.job_timeout.map(|d| d.as_secs()).unwrap_or_default();
                let error = format!(
                    "the job ran longer than the server's limit of {limit} s (--job-timeout-s) and was stopped"
                );
                ctx.block_on(store.finish_job(
                    &job_id,
                    &ctx.owner,
                    JobState::Failed,
                    None,
                    Some(&error),
                ))
            }
            _ => {
                ctx.block_on(store.finish_job(&job_id, &ctx.owner, JobState::Cancelled, None, None))
            }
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
