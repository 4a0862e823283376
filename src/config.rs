//! Configuration of `seakeep serve`: one clap struct, every field also settable from the environment
//! (`SEAKEEP_*`), each default explained where it is declared.

use std::net::SocketAddr;
use std::path::PathBuf;

#[derive(Debug, Clone, clap::Args)]
pub struct ServeConfig {
    /// Address to listen on. Loopback by default: the server has no TLS, so exposing it is a deliberate act.
    #[arg(long, env = "SEAKEEP_BIND", default_value = "127.0.0.1:8080")]
    pub bind: SocketAddr,

    /// Directory for the SQLite store, upload temporaries and, unless --artifacts says otherwise, the
    /// datasets and checkpoints. Relative to the working directory, so `make serve` keeps everything
    /// under ./var.
    #[arg(long, env = "SEAKEEP_DATA_DIR", default_value = "./var")]
    pub data_dir: PathBuf,

    /// Where datasets, checkpoints and training state live: a directory (default: the data
    /// directory; with a Postgres store, one every node mounts: NFS, Lustre) or S3-compatible object
    /// storage, `s3://bucket/prefix`, configured by the AWS environment (AWS_ENDPOINT,
    /// AWS_DEFAULT_REGION, AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, AWS_ALLOW_HTTP). The store
    /// records paths relative to it.
    #[arg(long, env = "SEAKEEP_ARTIFACTS")]
    pub artifacts: Option<String>,

    /// With s3:// artifacts, the local directory for downloaded checkpoints (libtorch reads files),
    /// the state of runs this node trains, and upload temporaries. Default: `artifacts-cache` in the
    /// data directory.
    #[arg(long, env = "SEAKEEP_ARTIFACTS_CACHE")]
    pub artifacts_cache: Option<PathBuf>,

    /// Where jobs, runs and metrics live: `sqlite` (the default: a file in the data directory, one
    /// machine) or `postgres://user[:password]@host[:port]/database`, shared by an API node and any
    /// number of `seakeep worker` processes on other machines.
    #[arg(long, env = "SEAKEEP_STORE", hide_env_values = true)]
    pub store: Option<String>,

    /// How jobs run: leases, resumable state, time limit (the same flags as `seakeep worker`'s).
    #[command(flatten)]
    pub jobs: JobRunConfig,

    /// Training / generation worker threads. One by default: a neural-operator training run already uses
    /// every libtorch thread it is given, and two runs fighting for two cores are slower than one after another.
    #[arg(long, env = "SEAKEEP_WORKERS", default_value_t = 1)]
    pub workers: usize,

    /// libtorch intra-op threads per worker (and for predictions). Defaults to the number of cores.
    #[arg(long, env = "SEAKEEP_THREADS")]
    pub threads: Option<usize>,

    /// Bearer token required on every mutating and predict route when set. Health, version and metrics
    /// stay public so orchestrators can probe without credentials.
    #[arg(long, env = "SEAKEEP_API_TOKEN", hide_env_values = true)]
    pub api_token: Option<String>,

    /// Largest JSON request body in bytes. 64 MiB holds a prediction batch of 1,000 records of 1,000
    /// points (up to 12 characters a number: about 12-20 MB) with room to spare; dataset uploads have
    /// their own, larger limit.
    #[arg(long, env = "SEAKEEP_MAX_JSON_BYTES", default_value_t = 64 * 1024 * 1024)]
    pub max_json_bytes: usize,

    /// Largest dataset upload in bytes. 2 GiB holds the paper's biggest case (21,600 records of 1,000
    /// points, five float32 arrays, about 0.45 GB) several times over.
    #[arg(long, env = "SEAKEEP_MAX_UPLOAD_BYTES", default_value_t = 2 * 1024 * 1024 * 1024)]
    pub max_upload_bytes: u64,

    /// Predictions computed at once; more wait up to --predict-queue-wait-ms, then get 429. Defaults to
    /// the number of cores: with one libtorch thread each, that keeps every core busy without contention.
    #[arg(long, env = "SEAKEEP_MAX_CONCURRENT_PREDICTIONS")]
    pub max_concurrent_predictions: Option<usize>,

    /// libtorch threads per prediction. One: a 1,000-point record is too small to gain from more
    /// (measured with examples/http_bench: paper FNO p50 2.9 ms on 1 thread, 3.9 ms on 2); concurrency
    /// across requests uses the cores instead, and a batch of 32 records or more also takes the
    /// prediction slots free at that moment as extra threads (jobs/inference.rs).
    #[arg(long, env = "SEAKEEP_PREDICT_THREADS", default_value_t = 1)]
    pub predict_threads: usize,

    /// How long a prediction may wait for a free slot before it is refused with 429 and Retry-After.
    #[arg(long, env = "SEAKEEP_PREDICT_QUEUE_WAIT_MS", default_value_t = 2000)]
    pub predict_queue_wait_ms: u64,

    /// Seconds given to in-flight requests after SIGINT/SIGTERM before the server exits anyway.
    #[arg(long, env = "SEAKEEP_SHUTDOWN_GRACE_S", default_value_t = 10)]
    pub shutdown_grace_s: u64,

    /// Most jobs waiting in the queue; a submission beyond it (a job, a generation, a whole study) is
    /// refused with 429 and Retry-After, never half-enqueued. 1,000 holds the largest study (nine kinds,
    /// four responses, ten trials: 360 jobs) twice over while keeping a runaway client from filling the
    /// database with work the single worker would need months for.
    #[arg(long, env = "SEAKEEP_MAX_QUEUED_JOBS", default_value_t = 1000)]
    pub max_queued_jobs: u64,

    /// Finished jobs (succeeded, failed, cancelled) older than this many days are deleted by a sweep that
    /// runs at start-up and hourly, with their events, runs, metric history, resume state and the files
    /// of failed generations. Jobs whose runs produced a registered model are kept with their history:
    /// models are deleted only on request (DELETE /v1/models/{id}). 0 keeps everything. 30 days keeps
    /// a month of history for dashboards and audits.
    #[arg(long, env = "SEAKEEP_RETENTION_DAYS", default_value_t = 30.0)]
    pub retention_days: f64,

    /// Most records one generation job may simulate. 100,000 is the simulator's own ceiling and about
    /// five times the paper's largest case (21,600 records); lower it on a shared server, where a single
    /// request for 100,000 600-s records holds the worker for hours.
    #[arg(long, env = "SEAKEEP_MAX_GENERATE_RECORDS", default_value_t = 100_000)]
    pub max_generate_records: usize,
}

/// Configuration of `seakeep worker`: a process with no HTTP that claims and runs jobs from a shared
/// store. The flags mean what they mean for `serve`.
#[derive(Debug, Clone, clap::Args)]
pub struct WorkerConfig {
    /// The shared store, `postgres://...` (a worker beside an SQLite server would need that server's
    /// data-directory lock; use `serve --workers N` there).
    #[arg(long, env = "SEAKEEP_STORE", hide_env_values = true)]
    pub store: String,

    /// The artifacts shared with the API node (datasets, checkpoints, resume state): the directory
    /// every node mounts, or `s3://bucket/prefix` (see `serve --artifacts`).
    #[arg(long, visible_alias = "data-dir", env = "SEAKEEP_ARTIFACTS")]
    pub artifacts: String,

    /// With s3:// artifacts, the local cache (see `serve --artifacts-cache`). Default:
    /// `seakeep-artifacts-cache` in the system's temporary directory; workers on one machine may share it.
    #[arg(long, env = "SEAKEEP_ARTIFACTS_CACHE")]
    pub artifacts_cache: Option<PathBuf>,

    /// Jobs run at once by this process (see `serve --workers`).
    #[arg(long, env = "SEAKEEP_WORKERS", default_value_t = 1)]
    pub workers: usize,

    /// libtorch threads per job; defaults to the cores divided by --workers, so a machine's workers
    /// do not oversubscribe its cores.
    #[arg(long, env = "SEAKEEP_THREADS")]
    pub threads: Option<usize>,

    #[command(flatten)]
    pub jobs: JobRunConfig,
}

/// How a node runs the jobs it claims: the flags `seakeep serve` and `seakeep worker` share.
#[derive(Debug, Clone, clap::Args)]
pub struct JobRunConfig {
    /// Seconds a claimed job stays a worker's without a heartbeat (renewed every sixth of it). 30 s
    /// rides out a busy database or a pause of a few seconds; on a shared store a dead worker's job
    /// waits about this long before another worker resumes it.
    #[arg(long, env = "SEAKEEP_LEASE_S", default_value_t = 30.0)]
    pub lease_s: f64,

    /// A running training job saves its resumable state (weights, best weights, epoch) at the first epoch
    /// boundary after this many seconds, so a crash costs at most about this much training. Saving the
    /// paper's FNO takes a few milliseconds; 30 s keeps that well under 1 % of the time.
    #[arg(long, env = "SEAKEEP_CHECKPOINT_INTERVAL_S", default_value_t = 30)]
    pub checkpoint_interval_s: u64,

    /// A job running longer than this many seconds, counted from its first start (restarts included),
    /// is stopped and failed with the reason, and its partial files are removed. 0 (the default) means
    /// no limit: the paper's presets legitimately train for days on a 2-core CPU (GRU 2x200, 500
    /// epochs of 10,000 records at ~21 records/s), so any fixed default would kill real work.
    #[arg(long, env = "SEAKEEP_JOB_TIMEOUT_S", default_value_t = 0)]
    pub job_timeout_s: u64,
}

impl Default for JobRunConfig {
    /// The flags' defaults.
    fn default() -> Self {
        JobRunConfig {
            lease_s: 30.0,
            checkpoint_interval_s: 30,
            job_timeout_s: 0,
        }
    }
}

impl JobRunConfig {
    /// The lease in milliseconds, refused when it cannot work (heartbeats every sixth).
    pub fn lease_ms(&self) -> anyhow::Result<i64> {
        let lease_s = self.lease_s;
        if !(lease_s.is_finite() && (0.6..=86_400.0).contains(&lease_s)) {
            anyhow::bail!("--lease-s must be between 0.6 and 86400 seconds, got {lease_s}");
        }
        Ok((lease_s * 1000.0).round() as i64)
    }

    /// The workers' settings, with `threads` libtorch threads each: a training saves its resumable
    /// state every `checkpoint_interval_s`; a job may run `job_timeout_s` (0: no limit).
    pub fn worker_settings(&self, threads: usize) -> anyhow::Result<crate::jobs::WorkerSettings> {
        Ok(crate::jobs::WorkerSettings {
            threads,
            resume_interval: std::time::Duration::from_secs(self.checkpoint_interval_s),
            job_timeout: (self.job_timeout_s > 0)
                .then(|| std::time::Duration::from_secs(self.job_timeout_s)),
            lease_ms: self.lease_ms()?,
        })
    }
}

impl WorkerConfig {
    pub fn artifacts_cache(&self) -> PathBuf {
        self.artifacts_cache
            .clone()
            .unwrap_or_else(|| std::env::temp_dir().join("seakeep-artifacts-cache"))
    }

    pub fn torch_threads(&self) -> usize {
        self.threads
            .unwrap_or_else(|| (or_cores(None) / self.workers.max(1)).max(1))
            .max(1)
    }
}

impl ServeConfig {
    /// A configuration for tests and embedding: loopback on a free port, the given data directory.
    pub fn for_data_dir(data_dir: impl Into<PathBuf>) -> ServeConfig {
        ServeConfig {
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
            data_dir: data_dir.into(),
            artifacts: None,
            artifacts_cache: None,
            store: None,
            jobs: JobRunConfig::default(),
            workers: 1,
            threads: Some(1),
            api_token: None,
            max_json_bytes: 64 * 1024 * 1024,
            max_upload_bytes: 2 * 1024 * 1024 * 1024,
            max_concurrent_predictions: None,
            predict_threads: 1,
            predict_queue_wait_ms: 2000,
            shutdown_grace_s: 10,
            max_queued_jobs: 1000,
            retention_days: 30.0,
            max_generate_records: 100_000,
        }
    }

    /// Where the artifacts are: `--artifacts`, or the data directory.
    pub fn artifacts_location(&self) -> anyhow::Result<crate::store::artifacts::Location> {
        match self.artifacts.as_deref() {
            None => Ok(crate::store::artifacts::Location::Local(
                self.data_dir.clone(),
            )),
            Some(value) => Ok(crate::store::artifacts::Location::parse(value)?),
        }
    }

    pub fn artifacts_cache(&self) -> PathBuf {
        self.artifacts_cache
            .clone()
            .unwrap_or_else(|| self.data_dir.join("artifacts-cache"))
    }

    /// Prediction slots: the configured number, or the machine's cores.
    pub fn prediction_slots(&self) -> usize {
        or_cores(self.max_concurrent_predictions)
    }

    /// libtorch threads to use: the configured number, or the machine's cores.
    pub fn torch_threads(&self) -> usize {
        or_cores(self.threads)
    }
}

/// A thread or slot count: the one asked for, or the machine's cores.
pub fn or_cores(asked: Option<usize>) -> usize {
    asked
        .unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        })
        .max(1)
}
