//! Server start-up and shutdown: lock the data directory, open and migrate the store, open (and, on
//! object storage, check) the artifacts, recover what a
//! previous run left (orphaned jobs, stray files, expired records), start the workers, serve
//! `api::router` until a signal, then drain. The HTTP layer itself is `api`.

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use tokio::net::TcpListener;

use crate::api::{router, AppState};
use crate::config::ServeConfig;
use crate::jobs::Workers;
use crate::store::artifacts::{Artifacts, Location};

/// Tells glibc's allocator to keep the memory libtorch frees for its next use. By default glibc gives
/// the freed top of a heap back to the kernel (trim threshold 128 KiB) and serves blocks of 128 KiB
/// and more (a one-record activation of a width-32 network, a 16-record chunk's) from fresh mappings,
/// so every forward pass faults its working set in again, page by page, zeroed by the kernel:
/// `examples/cold_call` counts 218 faults a one-record call before, none after; one-record calls gain
/// 15-20 % (bench/results/twin.md). The trim threshold is 64 MiB, above a 16-record FNO pass's working
/// set (its projection head alone holds two `[1000, 16, 128]` f32 activations, 8 MiB each): at 16 MiB,
/// a cold `seakeep predict` of 1,000 records with the paper FNO on 2 threads took 0.66-0.68 s, at 32
/// or 64 MiB 0.41-0.42 s, with a lower peak RSS (225 against 275-448 MB), and `bench operators`' first
/// three predictions after training took 0.57-0.65 s against a settled 0.38-0.41 s (AMD EPYC Zen 5,
/// bench/results/peers.md). The cost is that up to 64 MiB of freed heap stays with each allocator
/// arena that held that much. glibc's
/// own `MALLOC_TRIM_THRESHOLD_` or `MALLOC_MMAP_THRESHOLD_` in the environment wins over this. A
/// no-op off glibc.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        if std::env::var_os("MALLOC_TRIM_THRESHOLD_").is_some()
            || std::env::var_os("MALLOC_MMAP_THRESHOLD_").is_some()
        {
            return;
        }
        extern "C" {
            fn mallopt(param: i32, value: i32) -> i32;
        }
        // <malloc.h>
        const M_TRIM_THRESHOLD: i32 = -1;
        const M_MMAP_THRESHOLD: i32 = -3;
        // SAFETY: mallopt only sets the allocator's parameters, under its own lock.
        unsafe {
            mallopt(M_TRIM_THRESHOLD, 64 << 20);
            // glibc caps this at 32 MiB on 64-bit (HEAP_MAX_SIZE / 2); bigger blocks stay mappings
            mallopt(M_MMAP_THRESHOLD, 32 << 20);
        }
    }
}

/// A built server: data directory locked, store opened and migrated, orphaned jobs requeued, workers
/// started, listener bound, not yet serving.
pub struct Application {
    listener: TcpListener,
    state: AppState,
    workers: Workers,
    reaper: Option<tokio::task::JoinHandle<()>>,
    _locks: Vec<std::fs::File>,
}

/// One server per data directory: SQLite's single writer and the start-up requeue of orphaned jobs
/// both rely on it. The lock dies with the process, so a killed server never leaves it stale.
fn lock_data_dir(dir: &std::path::Path) -> anyhow::Result<std::fs::File> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join("seakeep.lock");
    let file = std::fs::OpenOptions::new()
        .create(true)
        .truncate(false)
        .write(true)
        .open(&path)
        .with_context(|| format!("opening {}", path.display()))?;
    match file.try_lock() {
        Ok(()) => Ok(file),
        Err(std::fs::TryLockError::WouldBlock) => anyhow::bail!(
            "another seakeep server is using the data directory {} (lock {} is held)",
            dir.display(),
            path.display()
        ),
        Err(std::fs::TryLockError::Error(e)) => {
            Err(e).with_context(|| format!("locking {}", path.display()))
        }
    }
}

impl Application {
    /// Opens the store under `config.data_dir`, records this start, and prepares to serve on `listener`
    /// (tests pass a listener bound to port 0).
    pub async fn build(config: ServeConfig, listener: TcpListener) -> anyhow::Result<Application> {
        keep_freed_memory();
        crate::api::telemetry::handle();
        let location = crate::store::Location::parse(config.store.as_deref())?;
        let settings = config.jobs.worker_settings(config.torch_threads())?;
        let lease_ms = settings.lease_ms;
        let artifacts_at = config.artifacts_location()?;
        // One server per data directory on SQLite (and per artifacts directory, which its start-up
        // sweep cleans); on a shared store the artifacts are every node's.
        let mut locks = Vec::new();
        if location == crate::store::Location::Sqlite {
            locks.push(lock_data_dir(&config.data_dir)?);
            if let Location::Local(dir) = &artifacts_at {
                if dir != &config.data_dir {
                    locks.push(lock_data_dir(dir)?);
                }
            }
        }
        let store = crate::store::open_for_node(&location, &config.data_dir).await?;
        let artifacts = Artifacts::open(&artifacts_at, &config.artifacts_cache()).await?;
        let store = store.with_artifacts(artifacts);
        store.record_start().await?;
        let reaper = if store.is_shared() {
            // Running jobs may be other nodes': only expired leases are theirs to lose, and files not
            // yet in the store may be another node's work in progress, so no orphan sweep either.
            store.reap_expired_leases().await?;
            store
                .artifacts()
                .ensure_layout()
                .with_context(|| format!("preparing {}", store.artifacts().describe()))?;
            Some(crate::jobs::worker::spawn_reaper(store.clone(), lease_ms))
        } else {
            let reaped = store.reap_leases_expiring_before(i64::MAX).await?;
            if reaped != Default::default() {
                tracing::warn!(
                    requeued = reaped.requeued,
                    failed = reaped.failed,
                    "jobs of a previous server run recovered"
                );
            }
            // After the reaper (which settles the runs of jobs it fails), before any writer starts.
            let orphans = crate::jobs::retention::clean_orphans(
                store.artifacts(),
                &store.file_owners().await?,
            )
            .await;
            if orphans.total() > 0 {
                tracing::warn!(?orphans, "files a previous server run left behind removed");
            }
            None
        };
        if let Some(keep) = crate::jobs::retention::retention(config.retention_days) {
            crate::jobs::retention::sweep(&store, keep).await?;
        }
        tch::set_num_threads(settings.threads as i32);
        let workers = Workers::start(
            config.workers,
            settings,
            store.clone(),
            tokio::runtime::Handle::current(),
            Arc::new(crate::jobs::execute),
        );
        let inference = Arc::new(crate::jobs::inference::Inference::new(
            store.artifacts().clone(),
            config.predict_threads,
            config.prediction_slots(),
            Duration::from_millis(config.predict_queue_wait_ms),
        ));
        let state = AppState {
            store,
            config: Arc::new(config),
            started: Instant::now(),
            workers: workers.waker(),
            inference,
        };
        Ok(Application {
            listener,
            state,
            workers,
            reaper,
            _locks: locks,
        })
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.listener.local_addr()
    }

    /// Serves until `shutdown` resolves, then lets in-flight requests finish (bounded by the configured
    /// grace period) and closes the store.
    pub async fn run_until(
        self,
        shutdown: impl Future<Output = ()> + Send + 'static,
    ) -> anyhow::Result<()> {
        let grace = Duration::from_secs(self.state.config.shutdown_grace_s);
        let store = self.state.store.clone();
        let sweeper =
            crate::jobs::retention::retention(self.state.config.retention_days).map(|keep| {
                let store = store.clone();
                tokio::spawn(async move {
                    let mut every = tokio::time::interval(crate::jobs::retention::SWEEP_EVERY);
                    every.tick().await; // the first tick is immediate; start-up already swept
                    loop {
                        every.tick().await;
                        if let Err(e) = crate::jobs::retention::sweep(&store, keep).await {
                            tracing::warn!("retention sweep failed: {e}");
                        }
                    }
                })
            });
        let app = router(self.state);
        let (stop_tx, mut stop_rx) = tokio::sync::watch::channel(false);
        let server = axum::serve(self.listener, app).with_graceful_shutdown(async move {
            shutdown.await;
            let _ = stop_tx.send(true);
        });
        let served = tokio::select! {
            result = server => result.context("serving HTTP"),
            _ = async move {
                let _ = stop_rx.wait_for(|stopped| *stopped).await;
                tokio::time::sleep(grace).await;
            } => {
                tracing::warn!(grace_s = grace.as_secs(), "in-flight requests outlived the shutdown grace period");
                Ok(())
            }
        };
        // Worker threads block on the store through the runtime: join them off the runtime's threads.
        let workers = self.workers;
        let _ = tokio::task::spawn_blocking(move || workers.shutdown()).await;
        if let Some(s) = sweeper {
            s.abort();
        }
        if let Some(r) = self.reaper {
            r.abort();
        }
        store.close().await;
        drop(self._locks);
        served
    }
}

/// Resolves on SIGINT or SIGTERM.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        if let Err(e) = tokio::signal::ctrl_c().await {
            tracing::error!("cannot listen for SIGINT: {e}");
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(e) => {
                tracing::error!("cannot listen for SIGTERM: {e}");
                std::future::pending::<()>().await;
            }
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => tracing::info!("SIGINT received, shutting down"),
        _ = terminate => tracing::info!("SIGTERM received, shutting down"),
    }
}
