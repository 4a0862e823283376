//! Studies: a row for the request, and its jobs (created in the same transaction, so a study is
//! enqueued whole or not at all).

use serde_json::Value;
use sqlx::FromRow;

use super::jobs::{append_event, queue_full, JobRow, QueueFull, JOB_COLUMNS};
use super::{now_rfc3339, Store, StoreError, Table};

#[derive(Debug, Clone, FromRow)]
pub struct StudyRow {
    pub id: String,
    pub name: String,
    pub dataset_id: String,
    pub request: super::JsonText<serde_json::Value>,
    pub created_at: String,
}

const STUDY_COLUMNS: &str = "id, name, dataset_id, request, created_at";

impl Table for StudyRow {
    const TABLE: &'static str = "studies";
    const COLUMNS: &'static str = STUDY_COLUMNS;
}

impl Store {
    /// Inserts the study and one queued training job per request in `jobs`, atomically; or nothing,
    /// when they would take the queue past `max_queued` jobs.
    pub async fn create_study(
        &self,
        name: &str,
        dataset_id: &str,
        request: &Value,
        jobs: &[Value],
        max_attempts: i64,
        max_queued: Option<i64>,
    ) -> Result<Result<(StudyRow, Vec<JobRow>), QueueFull>, StoreError> {
        let id = uuid::Uuid::now_v7().to_string();
        let now = now_rfc3339();
        let mut tx = self.submission_tx().await?;
        if let Some(full) = queue_full(&mut tx, jobs.len() as i64, max_queued).await? {
            return Ok(Err(full));
        }
        let study: StudyRow = on_tx!(&mut tx, |c| {
            sqlx::query_as(&format!(
            "INSERT INTO studies (id, name, dataset_id, request, created_at) VALUES ($1, $2, $3, $4, $5) \
             RETURNING {STUDY_COLUMNS}"
        ))
        .bind(&id)
        .bind(name)
        .bind(dataset_id)
        .bind(request.to_string())
        .bind(&now)
        .fetch_one(c).await?
        });
        let mut rows = Vec::with_capacity(jobs.len());
        for job in jobs {
            let job_id = uuid::Uuid::now_v7().to_string();
            let row: JobRow = on_tx!(&mut tx, |c| {
                sqlx::query_as(&format!(
                "INSERT INTO jobs (id, kind, state, request, max_attempts, dataset_id, study_id, created_at, updated_at) \
                 VALUES ($1, 'train', 'queued', $2, $3, $4, $5, $6, $7) RETURNING {JOB_COLUMNS}"
            ))
            .bind(&job_id)
            .bind(job.to_string())
            .bind(max_attempts)
            .bind(dataset_id)
            .bind(&id)
            .bind(&now)
            .bind(&now)
            .fetch_one(c).await?
            });
            append_event(
                &mut tx,
                &job_id,
                "state",
                &serde_json::json!({"state": super::jobs::JobState::Queued}),
            )
            .await?;
            rows.push(row);
        }
        tx.commit().await?;
        Ok(Ok((study, rows)))
    }

    pub async fn study(&self, id: &str) -> Result<Option<StudyRow>, StoreError> {
        self.by_id(id).await
    }

    pub async fn studies(
        &self,
        limit: i64,
        before: Option<&str>,
    ) -> Result<Vec<StudyRow>, StoreError> {
        self.page(limit, before).await
    }

    pub async fn jobs_of_study(&self, study_id: &str) -> Result<Vec<JobRow>, StoreError> {
        self.rows_where("study_id = $1 ORDER BY created_at, id", study_id)
            .await
    }
}
