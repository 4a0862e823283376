//! Artifacts in S3-compatible object storage through the `object_store` crate: `s3://bucket/prefix`,
//! configured by the usual AWS environment (`AWS_ENDPOINT` or `AWS_ENDPOINT_URL`, `AWS_DEFAULT_REGION`,
//! `AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`, `AWS_SESSION_TOKEN`, `AWS_ALLOW_HTTP=true` for a
//! local server over plain HTTP). Objects sit under the prefix with the same relative paths as files
//! in a directory. A local cache directory holds downloaded checkpoints (libtorch reads files) and the
//! training state of runs this node trains.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use bytes::Bytes;
use futures_util::stream::BoxStream;
use futures_util::{StreamExt, TryStreamExt};
use object_store::aws::{AmazonS3Builder, AmazonS3ConfigKey};
use object_store::path::Path as ObjectPath;
use object_store::prefix::PrefixStore;
use object_store::{ClientConfigKey, ObjectStore, RetryConfig, WriteMultipart};

use super::{remove_local, ArtifactError, Result, TMP_DIR};

/// Objects above this size go up as a multipart upload (S3 takes at most 5 GiB in one PUT, and a
/// retried PUT resends everything); below it, one PUT. Either way the object appears only when whole.
const MULTIPART_ABOVE: usize = 64 << 20;
/// Part size of a multipart upload (S3's minimum is 5 MiB), and how many go up at once.
const PART_BYTES: usize = 16 << 20;
const PARTS_IN_FLIGHT: usize = 4;

pub struct S3Artifacts {
    store: Arc<dyn ObjectStore>,
    /// The same bucket with few retries, for the start-up check: a wrong endpoint should fail the
    /// start in seconds, not after the minutes of retries that keep a long job alive.
    probe_store: Arc<dyn ObjectStore>,
    bucket: String,
    url: String,
    endpoint: String,
    cache: PathBuf,
    rt: tokio::runtime::Handle,
}

impl std::fmt::Debug for S3Artifacts {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("S3Artifacts")
            .field("url", &self.url)
            .field("endpoint", &self.endpoint)
            .field("cache", &self.cache)
            .finish()
    }
}

fn build(bucket: &str, prefix: &str, retry: RetryConfig) -> anyhow::Result<Arc<dyn ObjectStore>> {
    let s3 = AmazonS3Builder::from_env()
        .with_bucket_name(bucket)
        .with_config(
            AmazonS3ConfigKey::Client(ClientConfigKey::ConnectTimeout),
            "5 seconds",
        )
        .with_retry(retry)
        .build()
        .map_err(|e| anyhow::anyhow!("configuring S3 access to bucket '{bucket}': {e}"))?;
    Ok(if prefix.is_empty() {
        Arc::new(s3)
    } else {
        Arc::new(PrefixStore::new(s3, prefix))
    })
}

impl S3Artifacts {
    /// Builds the clients; must be called on the async runtime (its handle serves the blocking calls).
    pub fn connect(bucket: &str, prefix: &str, cache: PathBuf) -> anyhow::Result<S3Artifacts> {
        let probe = RetryConfig {
            max_retries: 1,
            retry_timeout: Duration::from_secs(10),
            ..Default::default()
        };
        let url = if prefix.is_empty() {
            format!("s3://{bucket}")
        } else {
            format!("s3://{bucket}/{prefix}")
        };
        let endpoint = std::env::var("AWS_ENDPOINT")
            .or_else(|_| std::env::var("AWS_ENDPOINT_URL"))
            .unwrap_or_else(|_| "AWS (no AWS_ENDPOINT set)".into());
        std::fs::create_dir_all(cache.join(TMP_DIR)).map_err(|e| {
            anyhow::anyhow!("creating the artifacts cache {}: {e}", cache.display())
        })?;
        Ok(S3Artifacts {
            store: build(bucket, prefix, RetryConfig::default())?,
            probe_store: build(bucket, prefix, probe)?,
            bucket: bucket.to_string(),
            url,
            endpoint,
            cache,
            rt: tokio::runtime::Handle::try_current()
                .map_err(|_| anyhow::anyhow!("S3 artifacts must be opened on the async runtime"))?,
        })
    }

    pub fn url(&self) -> &str {
        &self.url
    }

    pub fn cache(&self) -> &Path {
        &self.cache
    }

    /// Runs `f` to completion from a thread outside the runtime (job workers, `spawn_blocking`).
    pub(super) fn block_on<F: std::future::Future>(&self, f: F) -> F::Output {
        self.rt.block_on(f)
    }

    fn path(&self, rel: &str) -> Result<ObjectPath> {
        ObjectPath::parse(rel.trim_end_matches('/'))
            .map_err(|e| ArtifactError::Invalid(format!("'{rel}' is not an object key: {e}")))
    }

    fn err(
        &self,
        action: &'static str,
        rel: &str,
    ) -> impl FnOnce(object_store::Error) -> ArtifactError {
        let url = format!("{}/{rel}", self.url);
        move |source| ArtifactError::Object {
            action,
            url,
            source,
        }
    }

    /// Writes, reads back and deletes a small object with the probe client: the bucket exists, the
    /// endpoint answers and the credentials may write, read and delete.
    pub async fn probe(&self) -> anyhow::Result<()> {
        let key = ObjectPath::from(format!(".seakeep-probe-{}", uuid::Uuid::new_v4().simple()));
        let checked = async {
            self.probe_store
                .put(&key, Bytes::from_static(b"seakeep start-up check").into())
                .await?;
            self.probe_store.get(&key).await?.bytes().await?;
            self.probe_store.delete(&key).await
        }
        .await;
        checked.map_err(|e| {
            let what = match &e {
                object_store::Error::Unauthenticated { .. }
                | object_store::Error::PermissionDenied { .. } => format!(
                    "the S3 server at {} refused the credentials (AWS_ACCESS_KEY_ID, \
                     AWS_SECRET_ACCESS_KEY) for {}",
                    self.endpoint, self.url
                ),
                object_store::Error::NotFound { .. } => format!(
                    "bucket '{}' does not exist at {} (create it first)",
                    self.bucket, self.endpoint
                ),
                _ => format!(
                    "cannot reach the artifacts bucket {} at {}",
                    self.url, self.endpoint
                ),
            };
            anyhow::anyhow!("{what}: {e}")
        })
    }

    pub(super) async fn put(&self, rel: &str, bytes: Bytes) -> Result<()> {
        let path = self.path(rel)?;
        if bytes.len() <= MULTIPART_ABOVE {
            self.store
                .put(&path, bytes.into())
                .await
                .map_err(self.err("writing", rel))?;
            return Ok(());
        }
        let upload = self
            .store
            .put_multipart(&path)
            .await
            .map_err(self.err("starting the upload of", rel))?;
        let mut writer = WriteMultipart::new_with_chunk_size(upload, PART_BYTES);
        let mut offset = 0;
        while offset < bytes.len() {
            if let Err(e) = writer.wait_for_capacity(PARTS_IN_FLIGHT).await {
                let _ = writer.abort().await;
                return Err(self.err("uploading", rel)(e));
            }
            let end = (offset + PART_BYTES).min(bytes.len());
            writer.put(bytes.slice(offset..end));
            offset = end;
        }
        // finish() aborts the upload when a part failed: no partial object is left.
        writer
            .finish()
            .await
            .map_err(self.err("completing the upload of", rel))?;
        Ok(())
    }

    /// The object at `rel`, its body not read yet.
    async fn object(&self, rel: &str) -> Result<object_store::GetResult> {
        let path = self.path(rel)?;
        self.store
            .get(&path)
            .await
            .map_err(self.err("reading", rel))
    }

    pub(super) async fn get(&self, rel: &str) -> Result<Bytes> {
        let got = self.object(rel).await?;
        got.bytes().await.map_err(self.err("reading", rel))
    }

    pub(super) async fn stream(
        &self,
        rel: &str,
    ) -> Result<BoxStream<'static, std::result::Result<Bytes, std::io::Error>>> {
        let got = self.object(rel).await?;
        Ok(got.into_stream().map_err(std::io::Error::other).boxed())
    }

    /// The keys under the directory-like `rel/`.
    async fn keys_under(&self, rel: &str) -> Result<Vec<ObjectPath>> {
        let path = self.path(rel)?;
        self.store
            .list(Some(&path))
            .map_ok(|m| m.location)
            .try_collect()
            .await
            .map_err(self.err("listing", rel))
    }

    pub(super) async fn remove(&self, rel: &str) -> Result<()> {
        let path = self.path(rel)?;
        let mut keys = self.keys_under(rel).await?;
        keys.push(path);
        for key in keys {
            match self.store.delete(&key).await {
                Ok(()) | Err(object_store::Error::NotFound { .. }) => {}
                Err(e) => return Err(self.err("deleting", key.as_ref())(e)),
            }
        }
        let cached = self.cache.join(rel.trim_end_matches('/'));
        remove_local(&cached).map_err(ArtifactError::io("removing", &cached))
    }

    pub(super) async fn list(&self, dir: &str) -> Result<Vec<String>> {
        let path = self.path(dir)?;
        let listed = self
            .store
            .list_with_delimiter(Some(&path))
            .await
            .map_err(self.err("listing", dir))?;
        Ok(listed
            .common_prefixes
            .iter()
            .chain(listed.objects.iter().map(|o| &o.location))
            .filter_map(|p| p.filename().map(str::to_string))
            .collect())
    }

    /// Downloads every object under `rel/` into a fresh directory under the cache's tmp/; the caller
    /// renames it into place.
    async fn download_under(&self, rel: &str) -> Result<(PathBuf, Vec<String>)> {
        let keys = self.keys_under(rel).await?;
        let tmp = self
            .cache
            .join(TMP_DIR)
            .join(format!("download-{}", uuid::Uuid::new_v4().simple()));
        std::fs::create_dir_all(&tmp).map_err(ArtifactError::io("creating", &tmp))?;
        let mut names = Vec::new();
        let fetched: Result<()> = async {
            for key in &keys {
                let Some(name) = key.filename() else { continue };
                let bytes = self
                    .store
                    .get(key)
                    .await
                    .map_err(self.err("reading", key.as_ref()))?
                    .bytes()
                    .await
                    .map_err(self.err("reading", key.as_ref()))?;
                let file = tmp.join(name);
                std::fs::write(&file, &bytes).map_err(ArtifactError::io("writing", &file))?;
                names.push(name.to_string());
            }
            Ok(())
        }
        .await;
        if let Err(e) = fetched {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
        Ok((tmp, names))
    }

    /// Renames a filled temporary directory to `dest`; if another thread got there first, its copy
    /// (of the same immutable objects) stays.
    fn settle(tmp: &Path, dest: &Path) -> Result<()> {
        if let Some(parent) = dest.parent() {
            std::fs::create_dir_all(parent).map_err(ArtifactError::io("creating", parent))?;
        }
        match std::fs::rename(tmp, dest) {
            Ok(()) => Ok(()),
            Err(_) if dest.is_dir() => {
                let _ = std::fs::remove_dir_all(tmp);
                Ok(())
            }
            Err(e) => {
                let _ = std::fs::remove_dir_all(tmp);
                Err(ArtifactError::io("renaming into", dest)(e))
            }
        }
    }

    pub(super) async fn cached_dir(&self, rel: &str) -> Result<PathBuf> {
        let dest = self.cache.join(rel.trim_end_matches('/'));
        if dest.is_dir() {
            return Ok(dest);
        }
        let (tmp, names) = self.download_under(rel).await?;
        if names.is_empty() {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(ArtifactError::Invalid(format!(
                "{}/{rel}: no such checkpoint in the bucket",
                self.url
            )));
        }
        Self::settle(&tmp, &dest)?;
        Ok(dest)
    }

    /// Fills a temporary directory, uploads its files under `rel/` (removing what went up if one
    /// fails), then keeps the directory as the cache's copy.
    pub(super) fn publish_dir(
        &self,
        rel: &str,
        write: impl FnOnce(&Path) -> Result<()>,
    ) -> Result<PathBuf> {
        let rel = rel.trim_end_matches('/');
        let tmp = self
            .cache
            .join(TMP_DIR)
            .join(format!("publish-{}", uuid::Uuid::new_v4().simple()));
        std::fs::create_dir_all(&tmp).map_err(ArtifactError::io("creating", &tmp))?;
        if let Err(e) = write(&tmp) {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
        let uploaded = self.block_on(self.upload_dir(&tmp, rel, &[]));
        if let Err(e) = uploaded {
            let _ = self.block_on(self.remove(rel));
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
        let dest = self.cache.join(rel);
        Self::settle(&tmp, &dest)?;
        Ok(dest)
    }

    /// Uploads the files of `dir` as `rel/<name>`, in name order, those named in `last` at the end.
    async fn upload_dir(&self, dir: &Path, rel: &str, last: &[&str]) -> Result<Vec<String>> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .map_err(ArtifactError::io("reading", dir))?
            .flatten()
            .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .collect();
        names.sort_by_key(|n| (last.contains(&n.as_str()), n.clone()));
        for name in &names {
            let file = dir.join(name);
            let bytes = std::fs::read(&file).map_err(ArtifactError::io("reading", &file))?;
            self.put(&format!("{rel}/{name}"), Bytes::from(bytes))
                .await?;
        }
        Ok(names)
    }

    /// Fetches the training state under `prefix/` into `dir` if the bucket holds a complete one: the
    /// state file and the tensors it names. Returns the state file's text.
    pub(super) async fn download_state(
        &self,
        prefix: &str,
        dir: &Path,
        state: &str,
    ) -> Result<Option<String>> {
        let (tmp, names) = self.download_under(prefix).await?;
        let text = std::fs::read_to_string(tmp.join(state)).ok();
        if !text
            .as_deref()
            .is_some_and(|t| names_its_tensors(t, &names))
        {
            let _ = std::fs::remove_dir_all(&tmp);
            return Ok(None);
        }
        let _ = remove_local(dir);
        Self::settle(&tmp, dir)?;
        Ok(text)
    }

    /// Uploads the state in `dir` (tensors first, the state file last), then deletes the objects of
    /// files no longer in `dir` (an earlier epoch's tensors).
    pub(super) async fn upload_state(&self, prefix: &str, dir: &Path, state: &str) -> Result<()> {
        let names = self.upload_dir(dir, prefix, &[state]).await?;
        for key in self.keys_under(prefix).await? {
            let stale = key
                .filename()
                .is_some_and(|n| !names.iter().any(|m| m == n));
            if stale {
                match self.store.delete(&key).await {
                    Ok(()) | Err(object_store::Error::NotFound { .. }) => {}
                    Err(e) => return Err(self.err("deleting", key.as_ref())(e)),
                }
            }
        }
        Ok(())
    }
}

/// Whether a training state file's tensors are among `names`: `operators::resume` writes
/// `current-<epoch>` and `best-<epoch>` (and `lambda-<epoch>` when `has_lambda`) before the state
/// file that names the epoch. A state whose tensors went (a previous holder cleaning up) is not used.
fn names_its_tensors(state: &str, names: &[String]) -> bool {
    let Ok(v) = serde_json::from_str::<serde_json::Value>(state) else {
        return false;
    };
    let Some(epoch) = v["epoch"].as_u64() else {
        return false;
    };
    let mut needed = vec!["current", "best"];
    if v["has_lambda"].as_bool() == Some(true) {
        needed.push("lambda");
    }
    needed
        .iter()
        .all(|p| names.contains(&format!("{p}-{epoch}.safetensors")))
}
