//! What the artifacts keep, and for how long. At start-up (holding the data directory's lock, so no
//! other writer is alive) files and objects that nothing in the store owns are removed: half-written
//! temporaries, a checkpoint put in place by a process killed before it registered the model, resume
//! state of runs that will never resume. Periodically, finished jobs older than `--retention-days` are
//! deleted with what only they referenced.

use std::path::Path;
use std::time::Duration;

use crate::store::artifacts::{Artifacts, DATASETS_DIR, MODELS_DIR, RUNS_DIR};
use crate::store::jobs::{FileOwners, Swept};
use crate::store::{Store, StoreError};

/// How often the retention sweep runs after the one at start-up.
pub const SWEEP_EVERY: Duration = Duration::from_secs(3600);

/// Files removed at start-up, by kind.
#[derive(Debug, Default, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Orphans {
    pub temporaries: usize,
    pub checkpoints: usize,
    pub resume_dirs: usize,
    pub dataset_files: usize,
}

impl Orphans {
    pub fn total(&self) -> usize {
        self.temporaries + self.checkpoints + self.resume_dirs + self.dataset_files
    }
}

fn remove(path: &Path) -> bool {
    let removed = if path.is_dir() {
        std::fs::remove_dir_all(path)
    } else {
        std::fs::remove_file(path)
    };
    match removed {
        Ok(()) => true,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => false,
        Err(e) => {
            tracing::warn!("cannot remove {}: {e}", path.display());
            false
        }
    }
}

fn entries(dir: &Path) -> Vec<(String, std::path::PathBuf)> {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten()
                .map(|e| (e.file_name().to_string_lossy().into_owned(), e.path()))
                .collect()
        })
        .unwrap_or_default()
}

/// Removes every file or object of the artifacts that no row of the store owns. Only safe while no
/// job or upload is writing: the server calls it at start-up, before its workers and listener start.
pub async fn clean_orphans(artifacts: &Artifacts, owners: &FileOwners) -> Orphans {
    let mut o = Orphans::default();
    for (_, path) in entries(&artifacts.scratch_dir()) {
        o.temporaries += remove(&path) as usize;
    }
    for name in listed(artifacts, MODELS_DIR).await {
        let rel = format!("{MODELS_DIR}/{name}");
        if name.starts_with(".tmp-") {
            o.temporaries += removed(artifacts, &rel).await;
        } else if !owners.checkpoints.contains(&rel) {
            o.checkpoints += removed(artifacts, &rel).await;
        }
    }
    // On object storage a run's state is both mirrored and in the local cache.
    let mut runs = listed(artifacts, RUNS_DIR).await;
    runs.extend(
        entries(&artifacts.resume_root())
            .into_iter()
            .map(|(n, _)| n),
    );
    runs.sort();
    runs.dedup();
    for name in runs {
        if !owners.live_runs.contains(&name) {
            o.resume_dirs += removed(artifacts, &format!("{RUNS_DIR}/{name}")).await;
        }
    }
    for name in listed(artifacts, DATASETS_DIR).await {
        let rel = format!("{DATASETS_DIR}/{name}");
        if name.starts_with('.') && name.contains(".tmp-") {
            o.temporaries += removed(artifacts, &rel).await;
        } else if !name
            .strip_suffix(".npz")
            .is_some_and(|id| owners.datasets.contains(id))
        {
            o.dataset_files += removed(artifacts, &rel).await;
        }
    }
    let _ = artifacts.ensure_layout();
    o
}

async fn listed(artifacts: &Artifacts, dir: &str) -> Vec<String> {
    artifacts.list(dir).await.unwrap_or_else(|e| {
        tracing::warn!("cannot list {dir} of the artifacts: {e}");
        Vec::new()
    })
}

async fn removed(artifacts: &Artifacts, rel: &str) -> usize {
    match artifacts.remove(rel).await {
        Ok(()) => 1,
        Err(e) => {
            tracing::warn!("cannot remove {rel}: {e}");
            0
        }
    }
}

/// Deletes finished jobs that ended more than `retention` ago (see `Store::sweep_finished_jobs`), then
/// the resume directories of their runs and the files of the failed datasets deleted with them.
pub async fn sweep(store: &Store, retention: Duration) -> Result<Swept, StoreError> {
    let age = chrono::Duration::from_std(retention).unwrap_or(chrono::Duration::MAX);
    let cutoff = chrono::Utc::now()
        .checked_sub_signed(age)
        .unwrap_or(chrono::DateTime::<chrono::Utc>::MIN_UTC)
        .to_rfc3339_opts(chrono::SecondsFormat::Millis, true);
    let swept = store.sweep_finished_jobs(&cutoff).await?;
    let artifacts = store.artifacts();
    for run in &swept.run_ids {
        removed(artifacts, &format!("{RUNS_DIR}/{run}")).await;
    }
    for (id, path) in &swept.datasets {
        let rel = path
            .clone()
            .unwrap_or_else(|| super::ingest::dataset_rel_path(id));
        removed(artifacts, &rel).await;
    }
    if swept.jobs > 0 {
        tracing::info!(
            jobs = swept.jobs,
            runs = swept.run_ids.len(),
            datasets = swept.datasets.len(),
            studies = swept.studies,
            "retention sweep deleted finished jobs"
        );
    }
    Ok(swept)
}

/// `--retention-days` as a duration; `None` (keep everything) for 0 or a value that is not a number.
pub fn retention(days: f64) -> Option<Duration> {
    if !(days.is_finite() && days > 0.0) {
        return None;
    }
    Some(Duration::try_from_secs_f64(days * 86_400.0).unwrap_or(Duration::MAX))
}
