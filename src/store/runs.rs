//! Runs (one training trial of a job) and their metric history. A metric is one value per
//! (run, name, step); writing a step again replaces it, so a run resumed after a crash never holds a
//! step twice and never loses one.

use serde::Serialize;
use serde_json::Value;
use sqlx::FromRow;

use super::{now_ms, now_rfc3339, JsonText, Store, StoreError, Table};
use crate::build_info;

text_enum!(
    "run state",
    /// Where a run (one trial of a job) stands (the `state` column): `running` from its start until
    /// it ends `succeeded` (its model registered), `failed` or `cancelled`; a run interrupted by a
    /// shutdown stays `running` until its requeued job resumes it.
    pub enum RunState {
        Running = "running",
        Succeeded = "succeeded",
        Failed = "failed",
        Cancelled = "cancelled",
    }
);

#[derive(Debug, Clone, FromRow)]
pub struct RunRow {
    pub id: String,
    pub job_id: String,
    pub trial: i64,
    pub kind: String,
    pub response: String,
    pub dataset_id: String,
    pub params: JsonText<Value>,
    pub state: RunState,
    pub code_version: String,
    pub test_metrics: Option<JsonText<Value>>,
    pub train_seconds: Option<f64>,
    pub started_at: String,
    pub finished_at: Option<String>,
}

#[derive(Debug, Clone, FromRow, Serialize, PartialEq)]
pub struct MetricPoint {
    pub name: String,
    pub step: i64,
    pub value: f64,
    /// Unix milliseconds when the value was logged.
    pub wall_ms: i64,
}

const RUN_COLUMNS: &str =
    "id, job_id, trial, kind, response, dataset_id, params, state, code_version, \
    test_metrics, train_seconds, started_at, finished_at";

impl Table for RunRow {
    const TABLE: &'static str = "runs";
    const COLUMNS: &'static str = RUN_COLUMNS;
}

/// Filters of `Store::runs`; `None` matches everything.
#[derive(Debug, Default)]
pub struct RunFilter<'a> {
    pub before: Option<&'a str>,
    pub job_id: Option<&'a str>,
    pub kind: Option<&'a str>,
    pub response: Option<&'a str>,
    pub dataset_id: Option<&'a str>,
    pub state: Option<RunState>,
}

pub struct NewRun<'a> {
    pub job_id: &'a str,
    pub trial: i64,
    pub kind: &'a str,
    pub response: &'a str,
    pub dataset_id: &'a str,
    pub params: &'a Value,
}

impl Store {
    /// The run of `(job, trial)`, created on first call; a resumed job gets its existing run back.
    pub async fn open_run(&self, new: &NewRun<'_>) -> Result<RunRow, StoreError> {
        let code_version = format!("{} ({})", build_info::VERSION, build_info::GIT_REVISION);
        let mut tx = self.write_tx().await?;
        on_tx!(&mut tx, |c| {
            sqlx::query(
            "INSERT INTO runs (id, job_id, trial, kind, response, dataset_id, params, state, code_version, started_at) \
             VALUES ($1, $2, $3, $4, $5, $6, $7, 'running', $8, $9) ON CONFLICT (job_id, trial) DO UPDATE SET state = 'running'",
        )
        .bind(uuid::Uuid::now_v7().to_string())
        .bind(new.job_id)
        .bind(new.trial)
        .bind(new.kind)
        .bind(new.response)
        .bind(new.dataset_id)
        .bind(new.params.to_string())
        .bind(code_version)
        .bind(now_rfc3339())
        .execute(c).await?.rows_affected()
        });
        let run = on_tx!(&mut tx, |c| sqlx::query_as(&format!(
            "SELECT {RUN_COLUMNS} FROM runs WHERE job_id = $1 AND trial = $2"
        ))
        .bind(new.job_id)
        .bind(new.trial)
        .fetch_one(c)
        .await?);
        tx.commit().await?;
        Ok(run)
    }

    pub async fn run(&self, id: &str) -> Result<Option<RunRow>, StoreError> {
        self.by_id(id).await
    }

    /// Newest first, optionally only those of one job, kind, response, dataset or state.
    pub async fn runs(
        &self,
        filter: &RunFilter<'_>,
        limit: i64,
    ) -> Result<Vec<RunRow>, StoreError> {
        Ok(on_pool!(self, |p| {
            sqlx::query_as(&format!(
            "SELECT {RUN_COLUMNS} FROM runs WHERE ($1 IS NULL OR id < $1) AND ($2 IS NULL OR job_id = $2) \
             AND ($3 IS NULL OR kind = $3) AND ($4 IS NULL OR response = $4) AND ($5 IS NULL OR dataset_id = $5) \
             AND ($6 IS NULL OR state = $6) ORDER BY id DESC LIMIT $7"
        ))
        .bind(filter.before)
        .bind(filter.job_id)
        .bind(filter.kind)
        .bind(filter.response)
        .bind(filter.dataset_id)
        .bind(filter.state)
        .bind(limit)
        .fetch_all(p).await?
        }))
    }

    pub async fn runs_of_job(&self, job_id: &str) -> Result<Vec<RunRow>, StoreError> {
        self.rows_where("job_id = $1 ORDER BY trial", job_id).await
    }

    /// Writes metric values (name, step, value) in one transaction.
    pub async fn log_metrics(
        &self,
        run_id: &str,
        points: &[(&str, i64, f64)],
    ) -> Result<(), StoreError> {
        let wall = now_ms();
        let mut tx = self.write_tx().await?;
        for (name, step, value) in points {
            on_tx!(&mut tx, |c| {
                sqlx::query(
                "INSERT INTO metrics (run_id, name, step, value, wall_ms) VALUES ($1, $2, $3, $4, $5) \
                 ON CONFLICT (run_id, name, step) DO UPDATE SET value = excluded.value, wall_ms = excluded.wall_ms",
            )
            .bind(run_id)
            .bind(name)
            .bind(step)
            .bind(value)
            .bind(wall)
            .execute(c).await?.rows_affected()
            });
        }
        tx.commit().await?;
        Ok(())
    }

    /// Metric history of a run, by name and step, optionally one name and only steps after `since_step`.
    pub async fn metric_history(
        &self,
        run_id: &str,
        name: Option<&str>,
        since_step: Option<i64>,
        limit: i64,
    ) -> Result<Vec<MetricPoint>, StoreError> {
        Ok(on_pool!(self, |p| {
            sqlx::query_as(
            "SELECT name, step, value, wall_ms FROM metrics WHERE run_id = $1 AND ($2 IS NULL OR name = $2) \
             AND ($3 IS NULL OR step > $3) ORDER BY step, name LIMIT $4",
        )
        .bind(run_id)
        .bind(name)
        .bind(since_step)
        .bind(limit)
        .fetch_all(p).await?
        }))
    }

    pub async fn finish_run(
        &self,
        id: &str,
        state: RunState,
        test_metrics: Option<&Value>,
        train_seconds: Option<f64>,
    ) -> Result<(), StoreError> {
        let mut tx = self.write_tx().await?;
        on_tx!(&mut tx, |c| {
            sqlx::query("UPDATE runs SET state = $1, test_metrics = $2, train_seconds = $3, finished_at = $4 WHERE id = $5")
            .bind(state)
            .bind(test_metrics.map(|m| m.to_string()))
            .bind(train_seconds)
            .bind(now_rfc3339())
            .bind(id)
            .execute(c).await?.rows_affected()
        });
        tx.commit().await?;
        Ok(())
    }
}
