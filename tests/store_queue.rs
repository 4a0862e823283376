//! The durable queue, on SQLite and on Postgres: claim order, leases, fencing, cancellation, crash reaping, idempotency,
//! and metric steps that are never duplicated.
use seakeep::store::jobs::{CancelOutcome, Enqueued, JobKind, JobState, Lease, NewJob};
use seakeep::store::runs::NewRun;
use seakeep::store::Store;
use serde_json::json;

#[macro_use]
mod postgres;

fn created(e: Enqueued) -> seakeep::store::jobs::JobRow {
    match e {
        Enqueued::Created(j) => j,
        other => panic!("expected a new job, got {other:?}"),
    }
}

/// A new training job with `params` and `max_attempts`: no idempotency key, dataset or generation.
async fn new_job(
    s: &Store,
    params: serde_json::Value,
    max_attempts: i64,
) -> seakeep::store::jobs::JobRow {
    created(
        s.enqueue_job(NewJob::new(JobKind::Train, &params, max_attempts), None)
            .await
            .unwrap(),
    )
}

/// Trial 0 of job `job_id`: an FNO for heave on dataset "d".
fn heave_run<'a>(job_id: &'a str, params: &'a serde_json::Value) -> NewRun<'a> {
    NewRun {
        job_id,
        trial: 0,
        kind: "fno",
        response: "heave",
        dataset_id: "d",
        params,
    }
}

async fn jobs_are_claimed_oldest_first_and_once(s: Store) {
    let a = new_job(&s, json!({"n": 1}), 3).await;
    let b = new_job(&s, json!({"n": 2}), 3).await;
    let first = s.claim_job("w1", 30_000).await.unwrap().unwrap();
    assert_eq!(first.id, a.id);
    assert_eq!(first.state, JobState::Running);
    assert_eq!(first.attempts, 1);
    let second = s.claim_job("w2", 30_000).await.unwrap().unwrap();
    assert_eq!(second.id, b.id);
    assert!(s.claim_job("w3", 30_000).await.unwrap().is_none());
}

async fn a_worker_that_lost_its_lease_cannot_write(s: Store) {
    let job = new_job(&s, json!({}), 3).await;
    s.claim_job("dead-worker", -1).await.unwrap().unwrap(); // lease already expired
    let reaped = s.reap_expired_leases().await.unwrap();
    assert_eq!(reaped.requeued, 1);
    let again = s.claim_job("new-worker", 30_000).await.unwrap().unwrap();
    assert_eq!(again.id, job.id);
    assert_eq!(again.attempts, 2);
    assert_eq!(
        s.renew_lease(&job.id, "dead-worker", 30_000).await.unwrap(),
        Lease::Lost
    );
    assert!(!s
        .finish_job(&job.id, "dead-worker", JobState::Succeeded, None, None)
        .await
        .unwrap());
    assert!(!s
        .report_progress(&job.id, "dead-worker", 0.5, "x", None)
        .await
        .unwrap());
    assert!(s
        .finish_job(
            &job.id,
            "new-worker",
            JobState::Succeeded,
            Some(&json!({"ok": 1})),
            None
        )
        .await
        .unwrap());
    let done = s.job(&job.id).await.unwrap().unwrap();
    assert_eq!(done.state, JobState::Succeeded);
    assert_eq!(done.progress, 1.0);
}

async fn out_of_attempts_jobs_fail_with_a_reason(s: Store) {
    let job = new_job(&s, json!({}), 2).await;
    for expected_requeued in [1, 0] {
        s.claim_job("w", -1).await.unwrap().unwrap();
        let reaped = s.reap_expired_leases().await.unwrap();
        assert_eq!(reaped.requeued, expected_requeued);
    }
    let failed = s.job(&job.id).await.unwrap().unwrap();
    assert_eq!(failed.state, JobState::Failed);
    assert!(failed.error.unwrap().contains("stopped responding 2 times"));
}

async fn cancelling_queued_running_and_finished_jobs(s: Store) {
    let queued = new_job(&s, json!({"a": 1}), 3).await;
    let running = new_job(&s, json!({"a": 2}), 3).await;
    // Claim order is oldest first: cancel the first before claiming so the second is claimed.
    assert!(
        matches!(s.cancel_job(&queued.id).await.unwrap(), CancelOutcome::Cancelled(j) if j.state == JobState::Cancelled)
    );
    let claimed = s.claim_job("w", 30_000).await.unwrap().unwrap();
    assert_eq!(claimed.id, running.id);
    assert!(
        matches!(s.cancel_job(&running.id).await.unwrap(), CancelOutcome::Requested(j) if j.cancel_requested)
    );
    assert_eq!(
        s.renew_lease(&running.id, "w", 30_000).await.unwrap(),
        Lease::Held {
            cancel_requested: true
        }
    );
    assert!(s
        .finish_job(&running.id, "w", JobState::Cancelled, None, None)
        .await
        .unwrap());
    assert!(matches!(
        s.cancel_job(&running.id).await.unwrap(),
        CancelOutcome::AlreadyFinished(_)
    ));
    assert!(matches!(
        s.cancel_job("no-such-job").await.unwrap(),
        CancelOutcome::NotFound
    ));
    let kinds: Vec<String> = s
        .job_events(&running.id, 0, 100)
        .await
        .unwrap()
        .into_iter()
        .map(|e| format!("{}:{}", e.kind, e.data))
        .collect();
    assert_eq!(kinds.len(), 4, "{kinds:?}");
    assert!(kinds[3].contains("cancelled"), "{kinds:?}");
}

async fn idempotency_key_returns_the_first_job(s: Store) {
    // Training jobs of `params` under key k1 with the request's `digest`.
    let keyed = |params: serde_json::Value, digest: &'static str| {
        let s = &s;
        async move {
            s.enqueue_job(
                NewJob {
                    idempotency: Some(("k1", digest)),
                    ..NewJob::new(JobKind::Train, &params, 3)
                },
                None,
            )
            .await
            .unwrap()
        }
    };
    let first = created(keyed(json!({"x": 1}), "digest-a").await);
    match keyed(json!({"x": 1}), "digest-a").await {
        Enqueued::Existing(j) => assert_eq!(j.id, first.id),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        keyed(json!({"x": 2}), "digest-b").await,
        Enqueued::KeyReused(_)
    ));
    assert_eq!(s.jobs(None, 10, None).await.unwrap().len(), 1);
}

async fn metric_steps_are_replaced_not_duplicated(s: Store) {
    let job = new_job(&s, json!({}), 3).await;
    let params = json!({});
    let new = heave_run(&job.id, &params);
    let run = s.open_run(&new).await.unwrap();
    s.log_metrics(&run.id, &[("train_loss", 1, 0.5), ("train_loss", 2, 0.4)])
        .await
        .unwrap();
    // A resumed attempt gets the same run and writes step 2 again.
    let resumed = s.open_run(&new).await.unwrap();
    assert_eq!(resumed.id, run.id);
    s.log_metrics(&run.id, &[("train_loss", 2, 0.35), ("train_loss", 3, 0.3)])
        .await
        .unwrap();
    let history = s
        .metric_history(&run.id, Some("train_loss"), None, 100)
        .await
        .unwrap();
    let steps: Vec<(i64, f64)> = history.iter().map(|p| (p.step, p.value)).collect();
    assert_eq!(steps, vec![(1, 0.5), (2, 0.35), (3, 0.3)]);
    let since = s.metric_history(&run.id, None, Some(2), 100).await.unwrap();
    assert_eq!(since.len(), 1);
}

/// Eight claimers at once (eight connections: on Postgres, eight concurrent transactions picking rows
/// `FOR UPDATE SKIP LOCKED`) take each of 24 jobs exactly once, and every job's claim is in its events.
async fn concurrent_claims_take_each_job_once(s: Store) {
    let mut ids = Vec::new();
    for n in 0..24 {
        let job = new_job(&s, json!({ "n": n }), 3).await;
        ids.push(job.id);
    }
    let mut tasks = Vec::new();
    for w in 0..8 {
        let s = s.clone();
        tasks.push(tokio::spawn(async move {
            let mut mine = Vec::new();
            while let Some(job) = s.claim_job(&format!("w{w}"), 30_000).await.unwrap() {
                mine.push(job.id);
            }
            mine
        }));
    }
    let mut claimed = Vec::new();
    for t in tasks {
        claimed.extend(t.await.unwrap());
    }
    claimed.sort();
    ids.sort();
    assert_eq!(claimed, ids, "every job claimed once, none twice");
    for id in &ids {
        let running = s
            .job_events(id, 0, 100)
            .await
            .unwrap()
            .into_iter()
            .filter(|e| e.data.contains("\"running\""))
            .count();
        assert_eq!(running, 1, "job {id}");
    }
}

/// A job's own writes go through a fenced handle: once the lease passed to another worker, a run, a
/// metric or a progress report from the old holder is refused and leaves nothing behind.
async fn fenced_writes_stop_when_the_lease_is_lost(s: Store) {
    let job = new_job(&s, json!({}), 3).await;
    let first = s.claim_job("old", -1).await.unwrap().unwrap();
    let old = s.fenced(&job.id, "old", first.attempts);
    let params = json!({});
    let new_run = heave_run(&job.id, &params);
    let run = old.open_run(&new_run).await.unwrap();
    old.log_metrics(&run.id, &[("train_loss", 1, 0.5)])
        .await
        .unwrap();
    assert_eq!(s.reap_expired_leases().await.unwrap().requeued, 1);
    let second = s.claim_job("new", 30_000).await.unwrap().unwrap();
    let err = old
        .log_metrics(&run.id, &[("train_loss", 2, 0.4)])
        .await
        .unwrap_err();
    assert!(
        matches!(err, seakeep::store::StoreError::LeaseLost { .. }),
        "{err}"
    );
    assert!(old.open_run(&new_run).await.is_err());
    assert!(!old
        .report_progress(&job.id, "old", 0.9, "x", None)
        .await
        .unwrap());
    let new = s.fenced(&job.id, "new", second.attempts);
    new.log_metrics(&run.id, &[("train_loss", 2, 0.3)])
        .await
        .unwrap();
    let steps: Vec<(i64, f64)> = s
        .metric_history(&run.id, None, None, 100)
        .await
        .unwrap()
        .iter()
        .map(|p| (p.step, p.value))
        .collect();
    assert_eq!(steps, vec![(1, 0.5), (2, 0.3)]);
}

/// A cancel reaches a job running in this process through its stop flag at once, not at the worker's
/// next lease renewal (every 5 s): the job here waits on nothing but that flag, with the heartbeat's
/// path out of reach (its executor gives up after 60 s and fails the job).
#[test]
fn a_cancel_stops_a_job_running_in_this_process_through_its_flag() {
    use std::sync::atomic::Ordering;
    use std::sync::{mpsc, Arc, Mutex};
    use std::time::{Duration, Instant};

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let s = rt.block_on(Store::open(dir.path())).unwrap();
    let (started_tx, started_rx) = mpsc::channel::<String>();
    let started_tx = Mutex::new(started_tx);
    let executor: Arc<seakeep::jobs::worker::Executor> =
        Arc::new(move |ctx: &seakeep::jobs::JobContext| {
            let _ = started_tx.lock().unwrap().send(ctx.job.id.clone());
            let t0 = Instant::now();
            while !ctx.stop.load(Ordering::SeqCst) {
                if t0.elapsed() > Duration::from_secs(60) {
                    return seakeep::jobs::JobOutcome::Failed("never asked to stop".into());
                }
                std::thread::sleep(Duration::from_millis(5));
            }
            seakeep::jobs::JobOutcome::Stopped
        });
    let workers = seakeep::jobs::Workers::start(
        1,
        seakeep::jobs::WorkerSettings {
            threads: 1,
            resume_interval: Duration::from_secs(30),
            job_timeout: None,
            lease_ms: seakeep::jobs::worker::LEASE_MS,
        },
        s.clone(),
        rt.handle().clone(),
        executor,
    );
    let waker = workers.waker();
    let job = created(
        rt.block_on(s.enqueue_job(NewJob::new(JobKind::Train, &json!({"n": 1}), 3), None))
            .unwrap(),
    );
    waker.wake();
    let running = started_rx.recv_timeout(Duration::from_secs(30)).unwrap();
    assert_eq!(running, job.id);
    assert!(
        !waker.stop_running("some-other-job"),
        "only the named job is stopped"
    );
    match rt.block_on(s.cancel_job(&job.id)).unwrap() {
        CancelOutcome::Requested(_) => {}
        other => panic!("a running job's cancel is a request, got {other:?}"),
    }
    assert!(waker.stop_running(&job.id), "the job runs in this process");
    let deadline = Instant::now() + Duration::from_secs(30);
    let done = loop {
        let j = rt.block_on(s.job(&job.id)).unwrap().unwrap();
        if j.state != JobState::Running {
            break j;
        }
        assert!(Instant::now() < deadline, "the job did not end");
        std::thread::sleep(Duration::from_millis(10));
    };
    assert_eq!(done.state, JobState::Cancelled, "{done:?}");
    assert!(
        !waker.stop_running(&job.id),
        "a finished job is no longer running here"
    );
    workers.shutdown();
}

on_both_engines!(
    jobs_are_claimed_oldest_first_and_once,
    a_worker_that_lost_its_lease_cannot_write,
    out_of_attempts_jobs_fail_with_a_reason,
    cancelling_queued_running_and_finished_jobs,
    idempotency_key_returns_the_first_job,
    metric_steps_are_replaced_not_duplicated,
    concurrent_claims_take_each_job_once,
    fenced_writes_stop_when_the_lease_is_lost,
);
