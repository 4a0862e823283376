//! Dataset generation jobs: run the simulator for a `SimulateRequest` on this worker's threads, write the
//! canonical NPZ atomically and mark the dataset ready (or failed, with the reason).

use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

use super::ingest;
use super::worker::{JobContext, JobOutcome, StopReason};
use crate::dataset::Format;
use crate::sea::{self, SeaError, SimulateRequest};
use crate::store::datasets::ReadyDataset;

/// The body of `POST /v1/datasets/generate`: the simulator request plus a dataset name.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct GenerateJob {
    pub dataset_id: String,
    pub name: String,
    pub simulation: SimulateRequest,
}

const PROGRESS_EVERY: Duration = Duration::from_millis(500);

pub fn run(ctx: &JobContext) -> JobOutcome {
    let job: GenerateJob = match serde_json::from_str(&ctx.job.request) {
        Ok(j) => j,
        Err(e) => {
            return JobOutcome::Failed(format!("stored request is not a generation request: {e}"))
        }
    };
    let artifacts = ctx.store.artifacts().clone();
    let started = Instant::now();
    let last_report = std::sync::Mutex::new(Instant::now() - PROGRESS_EVERY);
    let progress = |done: usize, total: usize| {
        let mut last = last_report.lock().unwrap_or_else(|e| e.into_inner());
        if last.elapsed() >= PROGRESS_EVERY || done == total {
            *last = Instant::now();
            drop(last);
            let fraction = done as f64 / total.max(1) as f64;
            ctx.progress(
                fraction,
                &format!("simulated {done} of {total} records"),
                Some(&json!({"records_done": done, "records_total": total})),
            );
        }
    };
    let pool = match rayon::ThreadPoolBuilder::new()
        .num_threads(ctx.threads)
        .build()
    {
        Ok(p) => p,
        Err(e) => return JobOutcome::Failed(format!("cannot start simulation threads: {e}")),
    };
    let generated = pool.install(|| sea::generate(&job.simulation, &progress, &ctx.stop));
    let ds = match generated {
        Ok(ds) => ds,
        Err(SeaError::Cancelled) => {
            if ctx.stop_reason() == Some(StopReason::Cancelled) {
                let _ = ctx.block_on(
                    ctx.store
                        .mark_dataset_failed(&job.dataset_id, "generation cancelled"),
                );
            }
            return JobOutcome::Stopped;
        }
        Err(e) => {
            let msg = e.to_string();
            let _ = ctx.block_on(ctx.store.mark_dataset_failed(&job.dataset_id, &msg));
            return JobOutcome::Failed(msg);
        }
    };
    let sim_seconds = started.elapsed().as_secs_f64();
    let (rel, bytes, sha, mut summary) = match ingest::write_canonical_with(
        &artifacts,
        &job.dataset_id,
        &ds,
        Format::Npz,
        Some(&job.simulation.options.provenance()),
    ) {
        Ok(w) => w,
        Err(e) => {
            let msg = format!("writing the dataset failed: {e}");
            let _ = ctx.block_on(ctx.store.mark_dataset_failed(&job.dataset_id, &msg));
            return JobOutcome::Failed(msg);
        }
    };
    summary["simulation_seconds"] = Value::from(sim_seconds);
    let ready = ReadyDataset {
        format: Format::Npz.name(),
        path: &rel,
        bytes,
        sha256: &sha,
        summary: &summary,
    };
    if let Err(e) = ctx.block_on(ctx.store.mark_dataset_ready(&job.dataset_id, &ready)) {
        let _ = artifacts.remove_blocking(&rel);
        return JobOutcome::Failed(format!("recording the dataset failed: {e}"));
    }
    metrics::histogram!("seakeep_simulation_seconds").record(sim_seconds);
    JobOutcome::Succeeded(json!({
        "dataset_id": job.dataset_id,
        "records": ds.len(),
        "simulation_seconds": sim_seconds,
        "records_per_second": ds.len() as f64 / sim_seconds.max(1e-9),
    }))
}
