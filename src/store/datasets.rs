//! Dataset records: what was uploaded or generated, where its NPZ file lives, and its summary.

use serde_json::Value;
use sqlx::FromRow;

use super::{now_rfc3339, JsonText, Store, StoreError, Table};

text_enum!(
    "dataset status",
    /// Where a dataset stands (the `status` column): a generation job is `generating` it until its
    /// file is in place (`ready`) or the job ends without it (`failed`, with the reason in `error`);
    /// an upload is stored `ready`.
    pub enum DatasetStatus {
        Generating = "generating",
        Ready = "ready",
        Failed = "failed",
    }
);

#[derive(Debug, Clone, FromRow)]
pub struct DatasetRow {
    pub id: String,
    pub name: String,
    pub source: String,
    pub status: DatasetStatus,
    pub format: Option<String>,
    pub path: Option<String>,
    pub bytes: Option<i64>,
    pub sha256: Option<String>,
    pub summary: Option<JsonText<serde_json::Value>>,
    pub recipe: Option<JsonText<serde_json::Value>>,
    pub job_id: Option<String>,
    pub error: Option<String>,
    pub created_at: String,
}

const DATASET_COLUMNS: &str =
    "id, name, source, status, format, path, bytes, sha256, summary, recipe, job_id, error, created_at";

impl Table for DatasetRow {
    const TABLE: &'static str = "datasets";
    const COLUMNS: &'static str = DATASET_COLUMNS;
}

pub struct ReadyDataset<'a> {
    pub format: &'a str,
    pub path: &'a str,
    pub bytes: i64,
    pub sha256: &'a str,
    pub summary: &'a Value,
}

impl Store {
    /// A dataset whose file is already in place (an upload, after validation).
    pub async fn insert_ready_dataset(
        &self,
        id: &str,
        name: &str,
        ready: &ReadyDataset<'_>,
    ) -> Result<DatasetRow, StoreError> {
        Ok(on_pool!(self, |p| {
            sqlx::query_as(&format!(
            "INSERT INTO datasets (id, name, source, status, format, path, bytes, sha256, summary, created_at) \
             VALUES ($1, $2, 'upload', 'ready', $3, $4, $5, $6, $7, $8) RETURNING {DATASET_COLUMNS}"
        ))
        .bind(id)
        .bind(name)
        .bind(ready.format)
        .bind(ready.path)
        .bind(ready.bytes)
        .bind(ready.sha256)
        .bind(ready.summary.to_string())
        .bind(now_rfc3339())
        .fetch_one(p).await?
        }))
    }

    pub async fn mark_dataset_ready(
        &self,
        id: &str,
        ready: &ReadyDataset<'_>,
    ) -> Result<(), StoreError> {
        let mut tx = self.write_tx().await?;
        on_tx!(&mut tx, |c| {
            sqlx::query(
            "UPDATE datasets SET status = 'ready', format = $1, path = $2, bytes = $3, sha256 = $4, summary = $5, error = NULL \
             WHERE id = $6",
        )
        .bind(ready.format)
        .bind(ready.path)
        .bind(ready.bytes)
        .bind(ready.sha256)
        .bind(ready.summary.to_string())
        .bind(id)
        .execute(c).await?.rows_affected()
        });
        tx.commit().await?;
        Ok(())
    }

    pub async fn mark_dataset_failed(&self, id: &str, error: &str) -> Result<(), StoreError> {
        let mut tx = self.write_tx().await?;
        on_tx!(&mut tx, |c| sqlx::query(
            "UPDATE datasets SET status = 'failed', error = $1 WHERE id = $2"
        )
        .bind(error)
        .bind(id)
        .execute(c)
        .await?
        .rows_affected());
        tx.commit().await?;
        Ok(())
    }

    pub async fn dataset(&self, id: &str) -> Result<Option<DatasetRow>, StoreError> {
        self.by_id(id).await
    }

    pub async fn datasets(
        &self,
        limit: i64,
        before: Option<&str>,
    ) -> Result<Vec<DatasetRow>, StoreError> {
        self.page(limit, before).await
    }

    /// Jobs not yet finished that read this dataset: a dataset in use must not be deleted.
    pub async fn active_jobs_using_dataset(&self, id: &str) -> Result<i64, StoreError> {
        Ok(on_pool!(self, |p| sqlx::query_scalar(
            "SELECT COUNT(*) FROM jobs WHERE dataset_id = $1 AND state IN ('queued', 'running')",
        )
        .bind(id)
        .fetch_one(p)
        .await?))
    }

    pub async fn delete_dataset(&self, id: &str) -> Result<Option<DatasetRow>, StoreError> {
        self.delete_by_id(id).await
    }
}
