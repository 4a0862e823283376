//! What the data directory keeps, and for how long. At start-up (holding the directory's lock, so no
//! other writer is alive) files that nothing in the store owns are removed: half-written temporaries, a
//! checkpoint renamed into place by a process killed before it registered the model, resume state of
//! runs that will never resume. Periodically, finished jobs older than `--retention-days` are deleted
//! with what only they referenced.

use std::path::Path;
use std::time::Duration;

use crate::store::jobs::{FileOwners, Swept};
use crate::store::{Store, StoreError};

use super::ingest::{DATASETS_DIR, TMP_DIR};
use super::train::MODELS_DIR;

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

/// Removes every file under the data directory that no row of the store owns. Only safe while no job
/// or upload is writing: the server calls it at start-up, before its workers and listener start.
pub fn clean_orphans(data_dir: &Path, owners: &FileOwners) -> Orphans {
    let mut o = Orphans::default();
    for (_, path) in entries(&data_dir.join(TMP_DIR)) {
        o.temporaries += remove(&path) as usize;
    }
    for (name, path) in entries(&data_dir.join(MODELS_DIR)) {
        if name.starts_with(".tmp-") {
            o.temporaries += remove(&path) as usize;
        } else if !owners.checkpoints.contains(&format!("{MODELS_DIR}/{name}")) {
            o.checkpoints += remove(&path) as usize;
        }
    }
    for (name, path) in entries(&data_dir.join("runs")) {
        if !owners.live_runs.contains(&name) {
            o.resume_dirs += remove(&path) as usize;
        }
    }
    for (name, path) in entries(&data_dir.join(DATASETS_DIR)) {
        if name.starts_with('.') && name.contains(".tmp-") {
            o.temporaries += remove(&path) as usize;
        } else if !name
            .strip_suffix(".npz")
            .is_some_and(|id| owners.datasets.contains(id))
        {
            o.dataset_files += remove(&path) as usize;
        }
    }
    let _ = ensure_layout(data_dir);
    o
}

/// The directories under the data directory that jobs and uploads write into without creating them.
/// Every node calls it at start: on a shared artifacts directory, whichever comes first makes them.
pub fn ensure_layout(data_dir: &Path) -> std::io::Result<()> {
    std::fs::create_dir_all(data_dir.join(TMP_DIR))?;
    std::fs::create_dir_all(data_dir.join(DATASETS_DIR))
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
    let data_dir = store.data_dir();
    for run in &swept.run_ids {
        remove(&super::train::resume_dir(data_dir, run));
    }
    for (id, path) in &swept.datasets {
        let rel = path
            .clone()
            .unwrap_or_else(|| super::ingest::dataset_rel_path(id));
        remove(&data_dir.join(rel));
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
