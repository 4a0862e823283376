//! A worker node: `seakeep worker`, a process with no HTTP that claims jobs from a shared store, runs
//! them with the same pool as `serve --workers N`, and reaps the expired leases of workers that died.
//! Several such processes, on one machine or many, share one Postgres store and one artifacts
//! location (a directory every node mounts, or an S3 bucket).

use std::future::Future;
use std::sync::Arc;

use anyhow::Context;

use crate::config::WorkerConfig;
use crate::store::artifacts::{Artifacts, Location as ArtifactsAt};
use crate::store::Location;

use super::Workers;

/// Runs worker threads against `config.store` until `shutdown` resolves; running jobs then go back to
/// the queue (their resumable state kept) for another worker to resume.
pub async fn run(
    config: WorkerConfig,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> anyhow::Result<()> {
    let location = Location::parse(Some(&config.store))?;
    if location == Location::Sqlite {
        anyhow::bail!(
            "seakeep worker needs a shared store (--store postgres://...); with SQLite the server runs \
             the jobs itself: seakeep serve --workers N"
        );
    }
    if config.workers == 0 {
        anyhow::bail!("--workers must be at least 1 for a worker node");
    }
    let settings = config.jobs.worker_settings(config.torch_threads())?;
    let lease_ms = settings.lease_ms;
    let artifacts_at = ArtifactsAt::parse(&config.artifacts)?;
    let cache = config.artifacts_cache();
    let local = match &artifacts_at {
        ArtifactsAt::Local(dir) => dir.clone(),
        ArtifactsAt::S3 { .. } => cache.clone(),
    };
    let store = crate::store::open_for_node(&location, &local).await?;
    let store = store.with_artifacts(Artifacts::open(&artifacts_at, &cache).await?);
    store.record_start().await?;
    store
        .artifacts()
        .ensure_layout()
        .with_context(|| format!("preparing {}", store.artifacts().describe()))?;
    let threads = settings.threads;
    tch::set_num_threads(threads as i32);
    let reaper = super::worker::spawn_reaper(store.clone(), lease_ms);
    let workers = Workers::start(
        config.workers,
        settings,
        store.clone(),
        tokio::runtime::Handle::current(),
        Arc::new(super::execute),
    );
    tracing::info!(
        workers = config.workers,
        threads,
        artifacts = %store.artifacts().describe(),
        "seakeep worker claiming jobs"
    );
    shutdown.await;
    reaper.abort();
    // Worker threads block on the store through the runtime: join them off the runtime's threads.
    let _ = tokio::task::spawn_blocking(move || workers.shutdown()).await;
    store.close().await;
    Ok(())
}
