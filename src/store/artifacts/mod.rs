//! Where datasets, checkpoints and training state live (`--artifacts`): a local directory (the data
//! directory by default, or one every node mounts: NFS, Lustre) or S3-compatible object storage
//! (`s3://bucket/prefix`). Callers name an artifact by the relative, `/`-separated path the store
//! records (`datasets/<id>.npz`, `models/<id>/`, `runs/<run>/`); this module decides where its bytes go.
//!
//! Writes are all-or-nothing: a file is renamed into place, an object is one PUT or a multipart upload
//! completed at its end; a checkpoint directory is renamed into place, or its objects uploaded before
//! its model is registered and removed when the upload fails. What libtorch reads from a file
//! (checkpoints, training state) is, on S3, a copy in a local cache directory (`--artifacts-cache`).

mod local;
mod s3;

use std::path::{Path, PathBuf};
use std::sync::Arc;

use bytes::Bytes;
use futures_util::stream::BoxStream;

pub use local::LocalDir;
pub use s3::S3Artifacts;

#[derive(Debug, thiserror::Error)]
pub enum ArtifactError {
    #[error("{action} {path}: {source}")]
    Io {
        action: &'static str,
        path: String,
        source: std::io::Error,
    },
    #[error("{action} {url}: {source}")]
    Object {
        action: &'static str,
        url: String,
        source: object_store::Error,
    },
    #[error("writing {rel}: {message}")]
    Write { rel: String, message: String },
    #[error("{0}")]
    Invalid(String),
}

impl ArtifactError {
    pub(crate) fn io(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> Self {
        let path = path.display().to_string();
        move |source| ArtifactError::Io {
            action,
            path,
            source,
        }
    }

    /// Whether the artifact was not there (a read of something deleted meanwhile).
    pub fn is_not_found(&self) -> bool {
        match self {
            ArtifactError::Io { source, .. } => source.kind() == std::io::ErrorKind::NotFound,
            ArtifactError::Object { source, .. } => {
                matches!(source, object_store::Error::NotFound { .. })
            }
            ArtifactError::Invalid(_) | ArtifactError::Write { .. } => false,
        }
    }
}

pub type Result<T> = std::result::Result<T, ArtifactError>;

/// The `--artifacts` value, parsed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    Local(PathBuf),
    S3 { bucket: String, prefix: String },
}

impl Location {
    /// `s3://bucket[/prefix]` or a directory path; anything else with a `scheme://` is refused.
    pub fn parse(value: &str) -> Result<Location> {
        let value = value.trim();
        if let Some(rest) = value.strip_prefix("s3://") {
            let (bucket, prefix) = rest.split_once('/').unwrap_or((rest, ""));
            let prefix = prefix.trim_matches('/').to_string();
            let bucket_ok = (3..=63).contains(&bucket.len())
                && bucket.bytes().all(|b| {
                    b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-' || b == b'.'
                });
            if !bucket_ok {
                return Err(ArtifactError::Invalid(format!(
                    "--artifacts s3://BUCKET/PREFIX: '{bucket}' is not an S3 bucket name (3 to 63 \
                     lower-case letters, digits, '-' and '.')"
                )));
            }
            if prefix.split('/').any(|p| p == "." || p == "..")
                || object_store::path::Path::parse(&prefix).is_err()
            {
                return Err(ArtifactError::Invalid(format!(
                    "--artifacts s3://{bucket}/PREFIX: '{prefix}' is not a usable key prefix"
                )));
            }
            return Ok(Location::S3 {
                bucket: bucket.to_string(),
                prefix,
            });
        }
        if let Some((scheme, _)) = value.split_once("://") {
            return Err(ArtifactError::Invalid(format!(
                "--artifacts must be a directory or s3://bucket/prefix; '{scheme}://' is not supported"
            )));
        }
        if value.is_empty() {
            return Err(ArtifactError::Invalid(
                "--artifacts must be a directory or s3://bucket/prefix, got an empty value".into(),
            ));
        }
        Ok(Location::Local(PathBuf::from(value)))
    }
}

#[derive(Debug)]
enum Backend {
    Local(LocalDir),
    S3(S3Artifacts),
}

/// Handle to the artifacts; cheap to clone. The `*_blocking` methods are for threads outside the
/// async runtime (job workers, `spawn_blocking`); the others for async code.
#[derive(Debug, Clone)]
pub struct Artifacts {
    backend: Arc<Backend>,
}

/// Checks a relative artifact path: `/`-separated names, no `..`, nothing absolute. The store writes
/// them from ids it made, so a bad one is a bug or a tampered database, never user input.
fn check_rel(rel: &str) -> Result<()> {
    let ok = !rel.is_empty()
        && !rel.starts_with('/')
        && rel
            .trim_end_matches('/')
            .split('/')
            .all(|p| !p.is_empty() && p != "." && p != ".." && !p.contains('\\'));
    if ok {
        Ok(())
    } else {
        Err(ArtifactError::Invalid(format!(
            "'{rel}' is not a relative artifact path"
        )))
    }
}

impl Artifacts {
    /// Today's layout: everything under `root` on the local file system.
    pub fn local(root: impl Into<PathBuf>) -> Artifacts {
        Artifacts {
            backend: Arc::new(Backend::Local(LocalDir::new(root.into()))),
        }
    }

    /// Opens `location`; for S3, checks at once that the bucket answers and takes a write, a read and
    /// a delete with the credentials of the environment (`AWS_*`), so a wrong endpoint, bucket or key
    /// fails the start with a message naming it. `cache` holds S3 checkpoints and training state.
    pub async fn open(location: &Location, cache: &Path) -> anyhow::Result<Artifacts> {
        let backend = match location {
            Location::Local(root) => Backend::Local(LocalDir::new(root.clone())),
            Location::S3 { bucket, prefix } => {
                let s3 = S3Artifacts::connect(bucket, prefix, cache.to_path_buf())?;
                s3.probe().await?;
                Backend::S3(s3)
            }
        };
        Ok(Artifacts {
            backend: Arc::new(backend),
        })
    }

    /// `s3://bucket/prefix` or the directory, for messages.
    pub fn describe(&self) -> String {
        match &*self.backend {
            Backend::Local(l) => l.root().display().to_string(),
            Backend::S3(s) => s.url().to_string(),
        }
    }

    pub fn is_object_storage(&self) -> bool {
        matches!(&*self.backend, Backend::S3(_))
    }

    /// The directories uploads and jobs write into without creating them.
    pub fn ensure_layout(&self) -> Result<()> {
        std::fs::create_dir_all(self.scratch_dir())
            .map_err(ArtifactError::io("creating", &self.scratch_dir()))?;
        if let Backend::Local(l) = &*self.backend {
            let d = l.root().join(DATASETS_DIR);
            std::fs::create_dir_all(&d).map_err(ArtifactError::io("creating", &d))?;
        }
        Ok(())
    }

    /// A local directory for temporaries (an upload being received): `tmp/` under the directory, or
    /// under the cache for object storage.
    pub fn scratch_dir(&self) -> PathBuf {
        match &*self.backend {
            Backend::Local(l) => l.root().join(TMP_DIR),
            Backend::S3(s) => s.cache().join(TMP_DIR),
        }
    }

    /// Writes `bytes` as the file or object `rel`, all or nothing.
    pub fn put_blocking(&self, rel: &str, bytes: Bytes) -> Result<()> {
        check_rel(rel)?;
        match &*self.backend {
            Backend::Local(l) => l.put(rel, &bytes),
            Backend::S3(s) => s.block_on(s.put(rel, bytes)),
        }
    }

    /// The whole file or object `rel`.
    pub fn get_blocking(&self, rel: &str) -> Result<Bytes> {
        check_rel(rel)?;
        match &*self.backend {
            Backend::Local(l) => l.get(rel),
            Backend::S3(s) => s.block_on(s.get(rel)),
        }
    }

    /// `rel`'s bytes as a stream (downloads), starting the read now so a missing one is an error here.
    pub async fn stream(
        &self,
        rel: &str,
    ) -> Result<BoxStream<'static, std::result::Result<Bytes, std::io::Error>>> {
        check_rel(rel)?;
        match &*self.backend {
            Backend::Local(l) => l.stream(rel).await,
            Backend::S3(s) => s.stream(rel).await,
        }
    }

    /// Removes the file or object `rel`, or the directory / every object under `rel/`; what is
    /// already gone is no error.
    pub async fn remove(&self, rel: &str) -> Result<()> {
        check_rel(rel)?;
        match &*self.backend {
            Backend::Local(l) => l.remove(rel),
            Backend::S3(s) => s.remove(rel).await,
        }
    }

    pub fn remove_blocking(&self, rel: &str) -> Result<()> {
        check_rel(rel)?;
        match &*self.backend {
            Backend::Local(l) => l.remove(rel),
            Backend::S3(s) => s.block_on(s.remove(rel)),
        }
    }

    /// The names directly under the directory `dir` (files and subdirectories; objects and common
    /// prefixes), for the start-up sweep of orphans.
    pub async fn list(&self, dir: &str) -> Result<Vec<String>> {
        check_rel(dir)?;
        match &*self.backend {
            Backend::Local(l) => Ok(l.list(dir)),
            Backend::S3(s) => s.list(dir).await,
        }
    }

    /// Makes the directory artifact `rel` (a checkpoint): `write` fills a fresh local directory, which
    /// then appears as `rel` complete or not at all. Returns the local path it can be read from.
    pub fn publish_dir_blocking<E: std::fmt::Display>(
        &self,
        rel: &str,
        write: impl FnOnce(&Path) -> std::result::Result<(), E>,
    ) -> Result<PathBuf> {
        let write = |dir: &Path| {
            write(dir).map_err(|e| ArtifactError::Write {
                rel: rel.to_string(),
                message: e.to_string(),
            })
        };
        check_rel(rel)?;
        match &*self.backend {
            Backend::Local(l) => l.publish_dir(rel, write),
            Backend::S3(s) => s.publish_dir(rel, write),
        }
    }

    /// A local directory holding the directory artifact `rel` (a checkpoint) for libtorch to read: the
    /// directory itself, or on S3 the cache's copy, downloaded on first use. Checkpoints never change
    /// once written (a model id is never reused), so a cached copy stays valid until it is deleted.
    pub fn local_dir_blocking(&self, rel: &str) -> Result<PathBuf> {
        check_rel(rel)?;
        match &*self.backend {
            Backend::Local(l) => Ok(l.root().join(rel)),
            Backend::S3(s) => s.block_on(s.cached_dir(rel)),
        }
    }

    /// As `local_dir_blocking`, from async code (the download runs on the runtime).
    pub async fn local_dir(&self, rel: &str) -> Result<PathBuf> {
        check_rel(rel)?;
        match &*self.backend {
            Backend::Local(l) => Ok(l.root().join(rel)),
            Backend::S3(s) => s.cached_dir(rel).await,
        }
    }

    /// A training run's state directory (`runs/<run>`), local for the trainer. On S3 it lives in the
    /// cache and is mirrored to the bucket by `ResumeMirror`, so another node can resume the run.
    pub fn resume_dir(&self, run_id: &str) -> PathBuf {
        self.resume_root().join(run_id)
    }

    /// Removes a run's training state, local and mirrored (the cache's copy goes with the objects).
    pub fn remove_resume_blocking(&self, run_id: &str) {
        if let Err(e) = self.remove_blocking(&format!("{RUNS_DIR}/{run_id}")) {
            tracing::warn!(run = run_id, "cannot remove the training state: {e}");
        }
    }

    /// The local directory holding the runs' state directories.
    pub fn resume_root(&self) -> PathBuf {
        match &*self.backend {
            Backend::Local(l) => l.root().join(RUNS_DIR),
            Backend::S3(s) => s.cache().join(RUNS_DIR),
        }
    }

    /// A mirror of run `run_id`'s training state in the bucket; `None` for a local directory, which
    /// every node already sees.
    pub fn resume_mirror(&self, run_id: &str) -> Option<ResumeMirror> {
        match &*self.backend {
            Backend::Local(_) => None,
            Backend::S3(_) => Some(ResumeMirror {
                artifacts: self.clone(),
                run_id: run_id.to_string(),
                uploaded: None,
            }),
        }
    }

    fn s3(&self) -> Option<&S3Artifacts> {
        match &*self.backend {
            Backend::S3(s) => Some(s),
            Backend::Local(_) => None,
        }
    }
}

/// The layout, the same in a directory and in a bucket (the store records these relative paths).
pub const DATASETS_DIR: &str = "datasets";
pub const MODELS_DIR: &str = "models";
pub const RUNS_DIR: &str = "runs";
/// Temporaries: always local (`Artifacts::scratch_dir`), never in a bucket.
pub const TMP_DIR: &str = "tmp";

/// Removes a local file or directory; a missing one is no error.
pub(crate) fn remove_local(path: &Path) -> std::io::Result<()> {
    let removed = if path.is_dir() {
        std::fs::remove_dir_all(path)
    } else {
        std::fs::remove_file(path)
    };
    match removed {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// Keeps a run's training state (`operators::resume`'s files in `Artifacts::resume_dir`) in the
/// bucket: `restore` before training fetches what another node saved, `sync` after each epoch uploads
/// a newly saved state (its tensors first, `state.json` naming the epoch last, then the previous
/// epoch's objects go), so the bucket always holds one complete state or none.
pub struct ResumeMirror {
    artifacts: Artifacts,
    run_id: String,
    uploaded: Option<String>,
}

impl ResumeMirror {
    const STATE: &'static str = "state.json";

    fn prefix(&self) -> String {
        format!("{RUNS_DIR}/{}", self.run_id)
    }

    /// Downloads the mirrored state into the local state directory, if the bucket holds one and the
    /// directory does not. A state that cannot be read whole is skipped: the run trains from scratch.
    pub fn restore(&mut self) {
        let Some(s3) = self.artifacts.s3() else {
            return;
        };
        let dir = self.artifacts.resume_dir(&self.run_id);
        if dir.join(Self::STATE).is_file() {
            return;
        }
        match s3.block_on(s3.download_state(&self.prefix(), &dir, Self::STATE)) {
            Ok(Some(state)) => self.uploaded = Some(state),
            Ok(None) => {}
            Err(e) => {
                let _ = remove_local(&dir);
                tracing::warn!(run = %self.run_id, "mirrored training state not usable, training from scratch: {e}");
            }
        }
    }

    /// Uploads the local state if `state.json` changed since the last upload. Failures are logged:
    /// the run goes on and a later epoch tries again.
    pub fn sync(&mut self) {
        let Some(s3) = self.artifacts.s3() else {
            return;
        };
        let dir = self.artifacts.resume_dir(&self.run_id);
        let Ok(state) = std::fs::read_to_string(dir.join(Self::STATE)) else {
            return;
        };
        if self.uploaded.as_deref() == Some(state.as_str()) {
            return;
        }
        match s3.block_on(s3.upload_state(&self.prefix(), &dir, Self::STATE)) {
            Ok(()) => self.uploaded = Some(state),
            Err(e) => tracing::warn!(run = %self.run_id, "cannot mirror the training state: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn locations() {
        assert_eq!(
            Location::parse("s3://seakeep-artifacts/team/a/").unwrap(),
            Location::S3 {
                bucket: "seakeep-artifacts".into(),
                prefix: "team/a".into()
            }
        );
        assert_eq!(
            Location::parse("s3://bkt").unwrap(),
            Location::S3 {
                bucket: "bkt".into(),
                prefix: String::new()
            }
        );
        assert_eq!(
            Location::parse("/shared/seakeep").unwrap(),
            Location::Local("/shared/seakeep".into())
        );
        for (bad, says) in [
            ("s3://Upper_Case/x", "not an S3 bucket name"),
            ("s3://ok-bucket/a/../b", "not a usable key prefix"),
            ("gs://b/p", "'gs://' is not supported"),
            ("", "empty value"),
        ] {
            let err = Location::parse(bad).unwrap_err().to_string();
            assert!(err.contains(says), "{bad}: {err}");
        }
    }

    #[test]
    fn relative_paths_only() {
        for good in ["datasets/a.npz", "models/m", "runs/r/"] {
            check_rel(good).unwrap();
        }
        for bad in ["", "/etc/passwd", "models/../x", "a//b", "a\\b", "./a"] {
            assert!(check_rel(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_local_directory_keeps_todays_layout() {
        let root = tempfile::tempdir().unwrap();
        let a = Artifacts::local(root.path());
        a.ensure_layout().unwrap();
        a.put_blocking("datasets/d.npz", Bytes::from_static(b"npz"))
            .unwrap();
        assert_eq!(
            std::fs::read(root.path().join("datasets/d.npz")).unwrap(),
            b"npz"
        );
        assert_eq!(&a.get_blocking("datasets/d.npz").unwrap()[..], b"npz");
        let dir = a
            .publish_dir_blocking("models/m", |d| std::fs::write(d.join("model.json"), b"{}"))
            .unwrap();
        assert_eq!(dir, root.path().join("models/m"));
        assert_eq!(a.local_dir_blocking("models/m").unwrap(), dir);
        // a failed write leaves nothing, not even its temporary
        let failed = a.publish_dir_blocking("models/n", |d| {
            std::fs::write(d.join("model.json"), b"{").unwrap();
            Err("stopped half-way")
        });
        let err = failed.unwrap_err().to_string();
        assert!(
            err.contains("models/n") && err.contains("stopped half-way"),
            "{err}"
        );
        let mut names = std::fs::read_dir(root.path().join("models"))
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect::<Vec<_>>();
        names.sort();
        assert_eq!(names, ["m"]);
        a.remove_blocking("models/m").unwrap();
        a.remove_blocking("datasets/d.npz").unwrap();
        a.remove_blocking("datasets/d.npz").unwrap(); // already gone: fine
        assert!(!dir.exists() && !root.path().join("datasets/d.npz").exists());
        assert_eq!(a.resume_dir("r"), root.path().join("runs/r"));
        assert!(a.resume_mirror("r").is_none());
    }
}
