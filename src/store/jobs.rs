//! The durable job queue. A job is claimed by a worker with a lease (`lease_owner`, `lease_expires_ms`)
//! that the worker renews; every update a worker makes is guarded by `lease_owner = ?`, so a worker whose
//! lease was taken over cannot overwrite its successor. The reaper requeues expired leases (a dead
//! server) or fails them after `max_attempts`. Claiming is one UPDATE … RETURNING: SQLite has one writer;
//! on Postgres the row is picked `FOR UPDATE SKIP LOCKED`, so workers on several machines claim
//! different jobs at once without waiting for each other.

use serde::Serialize;
use serde_json::Value;
use sqlx::FromRow;

use super::{now_ms, now_rfc3339, Engine, JsonText, Store, StoreError, Table, Tx};

/// In a lease-guarded transaction (`Store::lease_guarded_tx`), runs `$sql` with `$bind`s: an UPDATE of
/// one running job that names its lease owner. Evaluates to the transaction, still open, where it
/// changed the row, and to `None` (nothing written) where this store's fence or the job's lease is
/// lost. In an `async fn` returning `Result<_, StoreError>`.
macro_rules! lease_guarded_update {
    ($store:expr, $sql:expr, $($bind:expr),+ $(,)?) => {
        match $store.lease_guarded_tx().await? {
            None => None,
            Some(mut tx) => {
                let updated = on_tx!(&mut tx, |c| sqlx::query($sql)
                    $(.bind($bind))+
                    .execute(c)
                    .await?
                    .rows_affected());
                (updated > 0).then_some(tx)
            }
        }
    };
}

text_enum!(
    "job state",
    /// A job's state (the `state` column, the `state` of its JSON and of its events).
    pub enum JobState {
        Queued = "queued",
        Running = "running",
        Succeeded = "succeeded",
        Failed = "failed",
        Cancelled = "cancelled",
    }
);

impl JobState {
    /// Succeeded, failed or cancelled: the job will not run again.
    pub fn is_terminal(self) -> bool {
        matches!(
            self,
            JobState::Succeeded | JobState::Failed | JobState::Cancelled
        )
    }
}

text_enum!(
    "job kind",
    /// What a job does (the `kind` column): each kind has its runner in `jobs::execute`.
    pub enum JobKind {
        Generate = "generate",
        Train = "train",
        Assess = "assess",
    }
);

#[derive(Debug, Clone, FromRow)]
pub struct JobRow {
    pub id: String,
    pub kind: JobKind,
    pub state: JobState,
    pub request: String,
    pub idempotency_key: Option<String>,
    pub attempts: i64,
    pub max_attempts: i64,
    pub lease_owner: Option<String>,
    pub lease_expires_ms: Option<i64>,
    pub cancel_requested: bool,
    pub progress: f64,
    pub message: Option<String>,
    pub error: Option<String>,
    pub result: Option<JsonText<serde_json::Value>>,
    pub dataset_id: Option<String>,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    pub updated_at: String,
}

/// A job to add (`Store::enqueue_job`).
#[derive(Clone, Copy)]
pub struct NewJob<'a> {
    pub kind: JobKind,
    /// The resolved request the worker runs.
    pub request: &'a Value,
    /// The client's idempotency key and the digest of its request.
    pub idempotency: Option<(&'a str, &'a str)>,
    pub max_attempts: i64,
    /// The dataset the job reads.
    pub dataset_id: Option<&'a str>,
    pub generates: Option<&'a GeneratedDataset<'a>>,
}

impl<'a> NewJob<'a> {
    /// A job without idempotency key or dataset.
    pub fn new(kind: JobKind, request: &'a Value, max_attempts: i64) -> Self {
        NewJob {
            kind,
            request,
            idempotency: None,
            max_attempts,
            dataset_id: None,
            generates: None,
        }
    }
}

/// The dataset a generation job will produce, recorded with the job in one transaction.
pub struct GeneratedDataset<'a> {
    pub dataset_id: &'a str,
    pub name: &'a str,
}

/// What a submission did: made a new job, or found the one with the same idempotency key.
#[derive(Debug)]
pub enum Enqueued {
    Created(JobRow),
    Existing(JobRow),
    /// The key was used before for a different request.
    KeyReused(JobRow),
    /// No room in the queue for this submission.
    QueueFull(QueueFull),
}

/// The queue holds `queued` jobs and may hold `limit`: a submission that would pass it is refused whole.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QueueFull {
    pub queued: i64,
    pub limit: i64,
}

/// What the retention sweep removed from the store; the caller removes the files named here.
#[derive(Debug, Clone, Default, Serialize, PartialEq, Eq)]
pub struct Swept {
    pub jobs: u64,
    /// Runs deleted with their jobs: their resume directories go too.
    pub run_ids: Vec<String>,
    /// Failed generated datasets deleted with their jobs, with the file each may have left.
    pub datasets: Vec<(String, Option<String>)>,
    pub studies: u64,
}

/// What a cancel request did.
#[derive(Debug)]
pub enum CancelOutcome {
    /// A queued job, cancelled at once.
    Cancelled(JobRow),
    /// A running job, asked to stop at its next batch boundary.
    Requested(JobRow),
    /// Already finished: nothing to cancel.
    AlreadyFinished(JobRow),
    NotFound,
}

/// The worker's view after renewing its lease.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lease {
    Held {
        cancel_requested: bool,
    },
    /// Taken over (the reaper requeued the job) or the job is gone: stop without writing.
    Lost,
}

#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq, Eq)]
pub struct Reaped {
    pub requeued: u64,
    pub failed: u64,
}

#[derive(Debug, Clone, FromRow, Serialize)]
pub struct JobEvent {
    pub seq: i64,
    pub job_id: String,
    pub kind: String,
    pub data: String,
    pub created_at: String,
}

pub(crate) const JOB_COLUMNS: &str = "id, kind, state, request, idempotency_key, attempts, max_attempts, lease_owner, \
    lease_expires_ms, cancel_requested, progress, message, error, result, dataset_id, created_at, started_at, \
    finished_at, updated_at";

impl Table for JobRow {
    const TABLE: &'static str = "jobs";
    const COLUMNS: &'static str = JOB_COLUMNS;
}

/// `FOR UPDATE SKIP LOCKED` where the engine has it (Postgres); SQLite's single writer needs none.
fn skip_locked(engine: Engine) -> &'static str {
    match engine {
        Engine::Sqlite => "",
        Engine::Postgres => " FOR UPDATE SKIP LOCKED",
    }
}

/// `FOR UPDATE` where the engine has it: a row read to decide a change stays as read until the commit.
fn for_update(engine: Engine) -> &'static str {
    match engine {
        Engine::Sqlite => "",
        Engine::Postgres => " FOR UPDATE",
    }
}

async fn job_in(tx: &mut Tx, id: &str, lock: &str) -> Result<Option<JobRow>, StoreError> {
    let sql = format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = $1{lock}");
    Ok(on_tx!(tx, |c| sqlx::query_as(&sql)
        .bind(id)
        .fetch_optional(c)
        .await?))
}

impl Store {
    /// Adds `job` in state `queued`, refusing (`Enqueued::QueueFull`) when `max_queued` jobs are already
    /// queued. With an idempotency key and the digest of the client's request, a repeated submission
    /// returns the first job; the same key with another digest is reported. The count and the insert
    /// share one submission transaction, so concurrent submissions cannot overshoot.
    pub async fn enqueue_job(
        &self,
        job: NewJob<'_>,
        max_queued: Option<i64>,
    ) -> Result<Enqueued, StoreError> {
        let NewJob {
            kind,
            request,
            idempotency,
            max_attempts,
            dataset_id,
            generates,
        } = job;
        let request_text = request.to_string();
        let mut tx = self.submission_tx().await?;
        if let Some((key, digest)) = idempotency {
            let existing: Option<(String, Option<String>)> = on_tx!(&mut tx, |c| sqlx::query_as(
                "SELECT id, request_digest FROM jobs WHERE idempotency_key = $1"
            )
            .bind(key)
            .fetch_optional(c)
            .await?);
            if let Some((id, stored_digest)) = existing {
                let job = job_in(&mut tx, &id, "")
                    .await?
                    .ok_or(sqlx::Error::RowNotFound)?;
                let same = stored_digest.as_deref() == Some(digest) && job.kind == kind;
                return Ok(if same {
                    Enqueued::Existing(job)
                } else {
                    Enqueued::KeyReused(job)
                });
            }
        }
        if let Some(full) = queue_full(&mut tx, 1, max_queued).await? {
            return Ok(Enqueued::QueueFull(full));
        }
        let id = uuid::Uuid::now_v7().to_string();
        let now = now_rfc3339();
        let sql = format!(
            "INSERT INTO jobs (id, kind, state, request, idempotency_key, request_digest, max_attempts, dataset_id, \
             created_at, updated_at) VALUES ($1, $2, 'queued', $3, $4, $5, $6, $7, $8, $8) RETURNING {JOB_COLUMNS}"
        );
        let job: JobRow = on_tx!(&mut tx, |c| sqlx::query_as(&sql)
            .bind(&id)
            .bind(kind)
            .bind(&request_text)
            .bind(idempotency.map(|(k, _)| k))
            .bind(idempotency.map(|(_, d)| d))
            .bind(max_attempts)
            .bind(dataset_id)
            .bind(&now)
            .fetch_one(c)
            .await?);
        append_event(
            &mut tx,
            &id,
            "state",
            &serde_json::json!({"state": JobState::Queued}),
        )
        .await?;
        if let Some(g) = generates {
            on_tx!(&mut tx, |c| sqlx::query(
                "INSERT INTO datasets (id, name, source, status, recipe, job_id, created_at) \
                 VALUES ($1, $2, 'generated', 'generating', $3, $4, $5)",
            )
            .bind(g.dataset_id)
            .bind(g.name)
            .bind(request_text.as_str())
            .bind(&id)
            .bind(&now)
            .execute(c)
            .await?
            .rows_affected());
        }
        tx.commit().await?;
        Ok(Enqueued::Created(job))
    }

    pub async fn job(&self, id: &str) -> Result<Option<JobRow>, StoreError> {
        self.by_id(id).await
    }

    /// Jobs newest first, optionally in one state, at most `limit`, older than the cursor id `before`.
    pub async fn jobs(
        &self,
        state: Option<JobState>,
        limit: i64,
        before: Option<&str>,
    ) -> Result<Vec<JobRow>, StoreError> {
        let sql = format!(
            "SELECT {JOB_COLUMNS} FROM jobs WHERE ($1 IS NULL OR state = $1) AND ($2 IS NULL OR id < $2) \
             ORDER BY id DESC LIMIT $3"
        );
        Ok(on_pool!(self, |p| sqlx::query_as(&sql)
            .bind(state)
            .bind(before)
            .bind(limit)
            .fetch_all(p)
            .await?))
    }

    /// Jobs per state, for the queue-depth gauges.
    pub async fn job_counts(&self) -> Result<Vec<(JobState, i64)>, StoreError> {
        Ok(on_pool!(self, |p| sqlx::query_as(
            "SELECT state, COUNT(*) FROM jobs GROUP BY state"
        )
        .fetch_all(p)
        .await?))
    }

    /// Claims the oldest queued job for `owner` with a lease of `lease_ms`.
    pub async fn claim_job(
        &self,
        owner: &str,
        lease_ms: i64,
    ) -> Result<Option<JobRow>, StoreError> {
        let now = now_rfc3339();
        let mut tx = self.write_tx().await?;
        let sql = format!(
            "UPDATE jobs SET state = 'running', lease_owner = $1, lease_expires_ms = $2, attempts = attempts + 1, \
             started_at = COALESCE(started_at, $3), updated_at = $3 \
             WHERE id = (SELECT id FROM jobs WHERE state = 'queued' ORDER BY created_at, id LIMIT 1{}) \
             AND state = 'queued' RETURNING {JOB_COLUMNS}",
            skip_locked(tx.engine())
        );
        let job: Option<JobRow> = on_tx!(&mut tx, |c| sqlx::query_as(&sql)
            .bind(owner)
            .bind(now_ms() + lease_ms)
            .bind(&now)
            .fetch_optional(c)
            .await?);
        if let Some(job) = &job {
            append_event(
                &mut tx,
                &job.id,
                "state",
                &serde_json::json!({"state": JobState::Running, "attempt": job.attempts, "owner": owner}),
            )
            .await?;
        }
        tx.commit().await?;
        Ok(job)
    }

    /// Extends the lease; tells the worker whether a cancel was asked for, or that it lost the job.
    pub async fn renew_lease(
        &self,
        id: &str,
        owner: &str,
        lease_ms: i64,
    ) -> Result<Lease, StoreError> {
        let row: Option<(bool,)> = on_pool!(self, |p| {
            sqlx::query_as(
            "UPDATE jobs SET lease_expires_ms = $1 WHERE id = $2 AND lease_owner = $3 AND state = 'running' \
             RETURNING cancel_requested",
        )
        .bind(now_ms() + lease_ms)
        .bind(id)
        .bind(owner)
        .fetch_optional(p)
        .await?
        });
        Ok(match row {
            Some((cancel_requested,)) => Lease::Held { cancel_requested },
            None => Lease::Lost,
        })
    }

    /// Records progress (0..1) and a message; appends a progress event. Returns false if the lease is lost.
    pub async fn report_progress(
        &self,
        id: &str,
        owner: &str,
        progress: f64,
        message: &str,
        event: Option<&Value>,
    ) -> Result<bool, StoreError> {
        let Some(mut tx) = lease_guarded_update!(
            self,
            "UPDATE jobs SET progress = $1, message = $2, updated_at = $3 WHERE id = $4 AND lease_owner = $5 \
             AND state = 'running'",
            progress.clamp(0.0, 1.0),
            message,
            now_rfc3339(),
            id,
            owner
        ) else {
            return Ok(false);
        };
        let data = match event {
            Some(v) => v.clone(),
            None => serde_json::json!({"progress": progress, "message": message}),
        };
        append_event(&mut tx, id, "progress", &data).await?;
        tx.commit().await?;
        Ok(true)
    }

    /// Moves a running job to a terminal state (guarded by the lease). Returns false if the lease is lost.
    pub async fn finish_job(
        &self,
        id: &str,
        owner: &str,
        state: JobState,
        result: Option<&Value>,
        error: Option<&str>,
    ) -> Result<bool, StoreError> {
        debug_assert!(state.is_terminal());
        let now = now_rfc3339();
        let Some(mut tx) = lease_guarded_update!(
            self,
            "UPDATE jobs SET state = $1, result = $2, error = $3, finished_at = $4, updated_at = $4, \
             lease_owner = NULL, lease_expires_ms = NULL, \
             progress = CASE WHEN $1 = 'succeeded' THEN 1.0 ELSE progress END \
             WHERE id = $5 AND lease_owner = $6 AND state = 'running'",
            state,
            result.map(|r| r.to_string()),
            error,
            &now,
            id,
            owner
        ) else {
            return Ok(false);
        };
        let mut data = serde_json::json!({"state": state});
        if let Some(e) = error {
            data["error"] = Value::from(e);
        }
        append_event(&mut tx, id, "state", &data).await?;
        settle_dependents(&mut tx, id, state, error).await?;
        tx.commit().await?;
        Ok(true)
    }

    /// Gives a running job back to the queue (graceful shutdown): the attempt is not counted.
    pub async fn release_job(&self, id: &str, owner: &str) -> Result<bool, StoreError> {
        let Some(mut tx) = lease_guarded_update!(
            self,
            "UPDATE jobs SET state = 'queued', lease_owner = NULL, lease_expires_ms = NULL, \
             attempts = CASE WHEN attempts > 0 THEN attempts - 1 ELSE 0 END, updated_at = $1 \
             WHERE id = $2 AND lease_owner = $3 AND state = 'running'",
            now_rfc3339(),
            id,
            owner
        ) else {
            return Ok(false);
        };
        append_event(
            &mut tx,
            id,
            "state",
            &serde_json::json!({"state": JobState::Queued, "reason": "server shutdown"}),
        )
        .await?;
        tx.commit().await?;
        Ok(true)
    }

    /// Cancels a queued job at once, or asks a running one to stop.
    pub async fn cancel_job(&self, id: &str) -> Result<CancelOutcome, StoreError> {
        let mut tx = self.write_tx().await?;
        let lock = for_update(tx.engine());
        let Some(job) = job_in(&mut tx, id, lock).await? else {
            return Ok(CancelOutcome::NotFound);
        };
        let now = now_rfc3339();
        let cancelled_now = match job.state {
            JobState::Queued => {
                on_tx!(&mut tx, |c| {
                    sqlx::query(
                    "UPDATE jobs SET state = 'cancelled', finished_at = $1, updated_at = $1 WHERE id = $2"
                )
                .bind(&now)
                .bind(id)
                .execute(c).await?.rows_affected()
                });
                append_event(
                    &mut tx,
                    id,
                    "state",
                    &serde_json::json!({"state": JobState::Cancelled}),
                )
                .await?;
                settle_dependents(&mut tx, id, JobState::Cancelled, None).await?;
                true
            }
            JobState::Running => {
                on_tx!(&mut tx, |c| sqlx::query(
                    "UPDATE jobs SET cancel_requested = TRUE, updated_at = $1 WHERE id = $2"
                )
                .bind(&now)
                .bind(id)
                .execute(c)
                .await?
                .rows_affected());
                append_event(&mut tx, id, "cancel_requested", &serde_json::json!({})).await?;
                false
            }
            _ => return Ok(CancelOutcome::AlreadyFinished(job)),
        };
        let fresh = job_in(&mut tx, id, "")
            .await?
            .ok_or(sqlx::Error::RowNotFound)?;
        tx.commit().await?;
        Ok(if cancelled_now {
            CancelOutcome::Cancelled(fresh)
        } else {
            CancelOutcome::Requested(fresh)
        })
    }

    /// Requeues running jobs whose lease has expired (their worker died), or fails those out of attempts.
    /// A job asked to cancel is cancelled rather than requeued.
    pub async fn reap_expired_leases(&self) -> Result<Reaped, StoreError> {
        self.reap_leases_expiring_before(now_ms()).await
    }

    /// As `reap_expired_leases`, for every lease expiring before `cutoff_ms`. At start-up, holding the
    /// data directory's lock, a server on SQLite passes `i64::MAX`: any job still marked running
    /// belonged to a process that is gone. On Postgres the rows are taken `FOR UPDATE SKIP LOCKED`: a
    /// lease being renewed, or another node's reaper, is left alone.
    pub async fn reap_leases_expiring_before(&self, cutoff_ms: i64) -> Result<Reaped, StoreError> {
        let now = now_rfc3339();
        let mut tx = self.write_tx().await?;
        let sql = format!(
            "SELECT id, attempts, max_attempts, cancel_requested FROM jobs \
             WHERE state = 'running' AND lease_expires_ms < $1 ORDER BY id{}",
            skip_locked(tx.engine())
        );
        let expired: Vec<(String, i64, i64, bool)> = on_tx!(&mut tx, |c| sqlx::query_as(&sql)
            .bind(cutoff_ms)
            .fetch_all(c)
            .await?);
        let mut reaped = Reaped::default();
        for (id, attempts, max_attempts, cancel_requested) in expired {
            let (state, error) = if cancel_requested {
                (JobState::Cancelled, None)
            } else if attempts >= max_attempts {
                reaped.failed += 1;
                (
                    JobState::Failed,
                    Some(format!(
                        "the worker running this job stopped responding {attempts} times (server crash or kill); giving up"
                    )),
                )
            } else {
                reaped.requeued += 1;
                (JobState::Queued, None)
            };
            let terminal = state.is_terminal();
            on_tx!(&mut tx, |c| {
                sqlx::query(
                "UPDATE jobs SET state = $1, error = $2, lease_owner = NULL, lease_expires_ms = NULL, updated_at = $3, \
                 finished_at = CASE WHEN $4 THEN $3 ELSE NULL END WHERE id = $5",
            )
            .bind(state)
            .bind(error.as_deref())
            .bind(&now)
            .bind(terminal)
            .bind(&id)
            .execute(c).await?.rows_affected()
            });
            let mut data = serde_json::json!({"state": state, "reason": "lease expired"});
            if let Some(e) = &error {
                data["error"] = Value::from(e.as_str());
            }
            append_event(&mut tx, &id, "state", &data).await?;
            if terminal {
                settle_dependents(&mut tx, &id, state, error.as_deref()).await?;
            }
        }
        tx.commit().await?;
        Ok(reaped)
    }

    /// Events of a job after `after_seq`, oldest first.
    pub async fn job_events(
        &self,
        job_id: &str,
        after_seq: i64,
        limit: i64,
    ) -> Result<Vec<JobEvent>, StoreError> {
        Ok(on_pool!(self, |p| {
            sqlx::query_as(
            "SELECT seq, job_id, kind, data, created_at FROM job_events WHERE job_id = $1 AND seq > $2 \
             ORDER BY seq LIMIT $3",
        )
        .bind(job_id)
        .bind(after_seq)
        .bind(limit)
        .fetch_all(p)
        .await?
        }))
    }
}

impl Store {
    /// Deletes finished jobs that ended before `cutoff` (RFC 3339), with their events, runs and metric
    /// history, and the failed generated datasets they leave. Jobs whose runs registered a model are
    /// kept: a model's training history lives as long as the model. Studies left with no job go too.
    pub async fn sweep_finished_jobs(&self, cutoff: &str) -> Result<Swept, StoreError> {
        let mut tx = self.write_tx().await?;
        let doomed: Vec<(String,)> = on_tx!(&mut tx, |c| {
            sqlx::query_as(
            "SELECT id FROM jobs WHERE state IN ('succeeded', 'failed', 'cancelled') \
             AND COALESCE(finished_at, updated_at) < $1 \
             AND NOT EXISTS (SELECT 1 FROM runs r JOIN models m ON m.run_id = r.id WHERE r.job_id = jobs.id)",
        )
        .bind(cutoff)
        .fetch_all(c)
        .await?
        });
        let mut swept = Swept::default();
        for (id,) in doomed {
            let runs: Vec<(String,)> = on_tx!(&mut tx, |c| sqlx::query_as(
                "SELECT id FROM runs WHERE job_id = $1"
            )
            .bind(&id)
            .fetch_all(c)
            .await?);
            swept.run_ids.extend(runs.into_iter().map(|(r,)| r));
            let datasets: Vec<(String, Option<String>)> = on_tx!(&mut tx, |c| {
                sqlx::query_as(
                "DELETE FROM datasets WHERE job_id = $1 AND status = 'failed' RETURNING id, path",
            )
            .bind(&id)
            .fetch_all(c)
            .await?
            });
            swept.datasets.extend(datasets);
            // Events, runs and metrics go by ON DELETE CASCADE.
            swept.jobs += on_tx!(&mut tx, |c| sqlx::query("DELETE FROM jobs WHERE id = $1")
                .bind(&id)
                .execute(c)
                .await?
                .rows_affected());
        }
        swept.studies = on_tx!(&mut tx, |c| {
            sqlx::query(
            "DELETE FROM studies WHERE created_at < $1 AND NOT EXISTS (SELECT 1 FROM jobs WHERE study_id = studies.id)",
        )
        .bind(cutoff)
        .execute(c)
        .await?
        .rows_affected()
        });
        tx.commit().await?;
        Ok(swept)
    }

    /// What the files under the data directory may belong to: runs still training (their resume state),
    /// registered models' checkpoint directories, and every dataset id.
    pub async fn file_owners(&self) -> Result<FileOwners, StoreError> {
        let live_runs: Vec<String> = on_pool!(self, |p| sqlx::query_scalar(
            "SELECT id FROM runs WHERE state = 'running'"
        )
        .fetch_all(p)
        .await?);
        let checkpoints: Vec<String> = on_pool!(self, |p| sqlx::query_scalar(
            "SELECT checkpoint_path FROM models"
        )
        .fetch_all(p)
        .await?);
        let datasets: Vec<String> =
            on_pool!(self, |p| sqlx::query_scalar("SELECT id FROM datasets")
                .fetch_all(p)
                .await?);
        Ok(FileOwners {
            live_runs: live_runs.into_iter().collect(),
            checkpoints: checkpoints.into_iter().collect(),
            datasets: datasets.into_iter().collect(),
        })
    }

    /// Registers a trained trial's model and marks its run succeeded in one transaction, so a crash
    /// leaves either both (the resumed job skips the trial) or neither (it trains the trial again).
    pub async fn register_trial(
        &self,
        model: &super::models::NewModel<'_>,
        test_metrics: &Value,
        train_seconds: f64,
    ) -> Result<(), StoreError> {
        let now = now_rfc3339();
        let mut tx = self.write_tx().await?;
        on_tx!(&mut tx, |c| {
            sqlx::query(
            "INSERT INTO models (id, name, run_id, kind, response, dataset_id, varying_ic, nt, dt, metrics, \
             checkpoint_path, created_at, responses) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13)",
        )
        .bind(model.id)
        .bind(model.name)
        .bind(model.run_id)
        .bind(model.kind)
        .bind(model.response)
        .bind(model.dataset_id)
        .bind(model.varying_ic)
        .bind(model.nt)
        .bind(model.dt)
        .bind(model.metrics.to_string())
        .bind(model.checkpoint_path)
        .bind(&now)
        .bind(model.responses_column())
        .execute(c).await?.rows_affected()
        });
        if let Some(run_id) = model.run_id {
            on_tx!(&mut tx, |c| {
                sqlx::query(
                "UPDATE runs SET state = 'succeeded', test_metrics = $1, train_seconds = $2, finished_at = $3 \
                 WHERE id = $4",
            )
            .bind(test_metrics.to_string())
            .bind(train_seconds)
            .bind(&now)
            .bind(run_id)
            .execute(c).await?.rows_affected()
            });
        }
        tx.commit().await?;
        Ok(())
    }
}

/// Owners of files under the data directory (see `Store::file_owners`).
#[derive(Debug, Default)]
pub struct FileOwners {
    pub live_runs: std::collections::HashSet<String>,
    pub checkpoints: std::collections::HashSet<String>,
    pub datasets: std::collections::HashSet<String>,
}

/// `Some` when `wanted` more jobs would take the queue past `max_queued`.
pub(crate) async fn queue_full(
    tx: &mut Tx,
    wanted: i64,
    max_queued: Option<i64>,
) -> Result<Option<QueueFull>, StoreError> {
    let Some(limit) = max_queued else {
        return Ok(None);
    };
    let queued: i64 = on_tx!(tx, |c| sqlx::query_scalar(
        "SELECT COUNT(*) FROM jobs WHERE state = 'queued'"
    )
    .fetch_one(c)
    .await?);
    Ok((queued + wanted > limit).then_some(QueueFull { queued, limit }))
}

/// A job that ended without success takes what it was making with it: its runs still marked running
/// end in the same state, and the dataset it was generating is marked failed with the reason.
async fn settle_dependents(
    tx: &mut Tx,
    job_id: &str,
    state: JobState,
    error: Option<&str>,
) -> Result<(), StoreError> {
    if state == JobState::Succeeded {
        return Ok(());
    }
    let now = now_rfc3339();
    on_tx!(tx, |c| sqlx::query(
        "UPDATE runs SET state = $1, finished_at = $2 WHERE job_id = $3 AND state = 'running'",
    )
    .bind(state)
    .bind(&now)
    .bind(job_id)
    .execute(c)
    .await?
    .rows_affected());
    let reason = match (state, error) {
        (_, Some(e)) => format!("generation {state}: {e}"),
        (_, None) => format!("generation {state}"),
    };
    on_tx!(tx, |c| {
        sqlx::query(
        "UPDATE datasets SET status = 'failed', error = $1 WHERE job_id = $2 AND status = 'generating'",
    )
    .bind(reason)
    .bind(job_id)
    .execute(c).await?.rows_affected()
    });
    Ok(())
}

/// Appends an event of a job. Every caller has written (or locked) the job's row earlier in the same
/// transaction, so on Postgres too the events of one job commit in the order of their `seq`: a reader
/// following `seq > last` never misses one that commits late with a smaller number.
pub(crate) async fn append_event(
    tx: &mut Tx,
    job_id: &str,
    kind: &str,
    data: &Value,
) -> Result<(), StoreError> {
    on_tx!(tx, |c| sqlx::query(
        "INSERT INTO job_events (job_id, kind, data, created_at) VALUES ($1, $2, $3, $4)"
    )
    .bind(job_id)
    .bind(kind)
    .bind(data.to_string())
    .bind(now_rfc3339())
    .execute(c)
    .await?
    .rows_affected());
    Ok(())
}
