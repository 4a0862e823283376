//! Artifacts in a local directory: today's layout under the data directory, or a directory every
//! node mounts. Files are replaced atomically (`dataset::atomic`), checkpoint directories renamed into
//! place from a temporary beside them.

use std::path::{Path, PathBuf};

use bytes::Bytes;
use futures_util::stream::BoxStream;
use futures_util::StreamExt;

use super::{remove_local, ArtifactError, Result};

#[derive(Debug)]
pub struct LocalDir {
    root: PathBuf,
}

impl LocalDir {
    pub fn new(root: PathBuf) -> LocalDir {
        LocalDir { root }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub(super) fn put(&self, rel: &str, bytes: &[u8]) -> Result<()> {
        let path = self.root.join(rel);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent).map_err(ArtifactError::io("creating", parent))?;
        }
        crate::dataset::atomic::write_atomic(&path, bytes)
            .map_err(|e| ArtifactError::Invalid(e.to_string()))
    }

    pub(super) fn get(&self, rel: &str) -> Result<Bytes> {
        let path = self.root.join(rel);
        std::fs::read(&path)
            .map(Bytes::from)
            .map_err(ArtifactError::io("reading", &path))
    }

    pub(super) async fn stream(
        &self,
        rel: &str,
    ) -> Result<BoxStream<'static, std::result::Result<Bytes, std::io::Error>>> {
        let path = self.root.join(rel);
        let file = tokio::fs::File::open(&path)
            .await
            .map_err(ArtifactError::io("opening", &path))?;
        Ok(tokio_util::io::ReaderStream::new(file).boxed())
    }

    pub(super) fn remove(&self, rel: &str) -> Result<()> {
        let path = self.root.join(rel.trim_end_matches('/'));
        remove_local(&path).map_err(ArtifactError::io("removing", &path))
    }

    pub(super) fn list(&self, dir: &str) -> Vec<String> {
        std::fs::read_dir(self.root.join(dir))
            .map(|rd| {
                rd.flatten()
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Fills `.tmp-<name>` beside the target, then renames it to the target.
    pub(super) fn publish_dir(
        &self,
        rel: &str,
        write: impl FnOnce(&Path) -> Result<()>,
    ) -> Result<PathBuf> {
        let dest = self.root.join(rel.trim_end_matches('/'));
        let (Some(parent), Some(name)) = (dest.parent(), dest.file_name()) else {
            return Err(ArtifactError::Invalid(format!(
                "'{rel}' names no directory"
            )));
        };
        std::fs::create_dir_all(parent).map_err(ArtifactError::io("creating", parent))?;
        let tmp = parent.join(format!(".tmp-{}", name.to_string_lossy()));
        let _ = std::fs::remove_dir_all(&tmp);
        let result = std::fs::create_dir_all(&tmp)
            .map_err(ArtifactError::io("creating", &tmp))
            .and_then(|()| write(&tmp))
            .and_then(|()| {
                std::fs::rename(&tmp, &dest).map_err(ArtifactError::io("renaming into", &dest))
            });
        match result {
            Ok(()) => Ok(dest),
            Err(e) => {
                let _ = std::fs::remove_dir_all(&tmp);
                Err(e)
            }
        }
    }
}
