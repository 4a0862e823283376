//! Dataset records: what was uploaded or generated, where its NPZ file lives, and its summary.

use serde_json::Value;
use sqlx::FromRow;

use super::{now_rfc3339, Store, StoreError};

#[derive(Debug, Clone, FromRow)]
pub struct DatasetRow {
    pub id: String,
    pub name: String,
    pub source: String,
    pub status: String,
    pub format: Option<String>,
    pub path: Option<String>,
    pub bytes: Option<i64>,
    pub sha256: Option<String>,
    pub summary: Option<String>,
    pub recipe: Option<String>,
    pub job_id: Option<String>,
    pub error: Option<String>,
    pub created_at: String,
}

const DATASET_COLUMNS: &str =
    "id, name, source, status, format, path, bytes, sha256, summary, recipe, job_id, error, created_at";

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
        Ok(sqlx::query_as(&format!(
            "INSERT INTO datasets (id, name, source, status, format, path, bytes, sha256, summary, created_at) \
             VALUES (?, ?, 'upload', 'ready', ?, ?, ?, ?, ?, ?) RETURNING {DATASET_COLUMNS}"
        ))
        .bind(id)
        .bind(name)
        .bind(ready.format)
        .bind(ready.path)
        .bind(ready.bytes)
        .bind(ready.sha256)
        .bind(ready.summary.to_string())
        .bind(now_rfc3339())
        .fetch_one(self.pool())
        .await?)
    }

    pub async fn mark_dataset_ready(
        &self,
        id: &str,
        ready: &ReadyDataset<'_>,
    ) -> Result<(), StoreError> {
        sqlx::query(
            "UPDATE datasets SET status = 'ready', format = ?, path = ?, bytes = ?, sha256 = ?, summary = ?, error = NULL \
             WHERE id = ?",
        )
        .bind(ready.format)
        .bind(ready.path)
        .bind(ready.bytes)
        .bind(ready.sha256)
        .bind(ready.summary.to_string())
        .bind(id)
        .execute(self.pool())
        .await?;
        Ok(())
    }

    pub async fn mark_dataset_failed(&self, id: &str, error: &str) -> Result<(), StoreError> {
        sqlx::query("UPDATE datasets SET status = 'failed', error = ? WHERE id = ?")
            .bind(error)
            .bind(id)
            .execute(self.pool())
            .await?;
        Ok(())
    }

    pub async fn dataset(&self, id: &str) -> Result<Option<DatasetRow>, StoreError> {
        Ok(sqlx::query_as(&format!(
            "SELECT {DATASET_COLUMNS} FROM datasets WHERE id = ?"
        ))
        .bind(id)
        .fetch_optional(self.pool())
        .await?)
    }

    pub async fn datasets(
        &self,
        limit: i64,
        before: Option<&str>,
    ) -> Result<Vec<DatasetRow>, StoreError> {
        Ok(sqlx::query_as(&format!(
            "SELECT {DATASET_COLUMNS} FROM datasets WHERE (?1 IS NULL OR id < ?1) ORDER BY id DESC LIMIT ?2"
        ))
        .bind(before)
        .bind(limit)
        .fetch_all(self.pool())
        .await?)
    }

    /// Jobs not yet finished that read this dataset: a dataset in use must not be deleted.
    pub async fn active_jobs_using_dataset(&self, id: &str) -> Result<i64, StoreError> {
        Ok(sqlx::query_scalar(
            "SELECT COUNT(*) FROM jobs WHERE dataset_id = ? AND state IN ('queued', 'running')",
        )
        .bind(id)
        .fetch_one(self.pool())
        .await?)
    }

    pub async fn delete_dataset(&self, id: &str) -> Result<Option<DatasetRow>, StoreError> {
        Ok(sqlx::query_as(&format!(
            "DELETE FROM datasets WHERE id = ? RETURNING {DATASET_COLUMNS}"
        ))
        .bind(id)
        .fetch_optional(self.pool())
        .await?)
    }
}
