//! The store: SQLite (one database file under the data directory, WAL journal) by default, or a
//! Postgres database shared by several machines (`--store postgres://...`). The schema is the same on
//! both, each engine with its own migrations embedded in the binary and applied on open; every query is
//! written once, in the SQL both engines speak (`$N` parameters), and run through `on_pool!`/`on_tx!`.
//! Knows SQL and nothing of HTTP; every query of the project lives here.

use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Arc;
use std::time::Duration;

use sqlx::postgres::{PgConnectOptions, PgPoolOptions};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{PgPool, Postgres, Sqlite, SqlitePool};

use crate::build_info;

/// Runs `$body` with `$p` bound to the store's pool, whichever engine it is: the body (one query, the
/// same SQL text for both) is compiled once per engine.
macro_rules! on_pool {
    ($store:expr, |$p:ident| $body:expr) => {
        match &$store.pool {
            $crate::store::Pool::Sqlite($p) => $body,
            $crate::store::Pool::Postgres($p) => $body,
        }
    };
}

/// As `on_pool!`, inside a transaction: `$c` is the transaction's connection.
macro_rules! on_tx {
    ($tx:expr, |$c:ident| $body:expr) => {
        match &mut *$tx {
            $crate::store::Tx::Sqlite(t) => {
                let $c = &mut **t;
                $body
            }
            $crate::store::Tx::Postgres(t) => {
                let $c = &mut **t;
                $body
            }
        }
    };
}

/// sqlx's `Type` of a value stored in a TEXT column of either engine: the engine's `str` type.
macro_rules! text_column {
    ([$($g:ident),*] $ty:ty) => {
        impl<$($g,)* DB: sqlx::Database> sqlx::Type<DB> for $ty
        where
            str: sqlx::Type<DB>,
        {
            fn type_info() -> DB::TypeInfo {
                <str as sqlx::Type<DB>>::type_info()
            }
            fn compatible(ty: &DB::TypeInfo) -> bool {
                <str as sqlx::Type<DB>>::compatible(ty)
            }
        }
    };
}

/// An enum stored as its name in a TEXT column of either engine, and named so in JSON: one list of
/// variants and names gives `ALL`, `as_str`, `Display`, `FromStr` (its error names the values) and
/// sqlx's `Type`/`Encode`/`Decode` through `str`.
macro_rules! text_enum {
    ($what:literal, $(#[$meta:meta])* pub enum $name:ident { $($(#[$vmeta:meta])* $variant:ident = $text:literal),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
        pub enum $name {
            $($(#[$vmeta])* #[serde(rename = $text)] $variant),+
        }

        impl $name {
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            pub fn as_str(self) -> &'static str {
                match self {
                    $($name::$variant => $text),+
                }
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl std::str::FromStr for $name {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                $name::ALL.iter().copied().find(|x| x.as_str() == s).ok_or_else(|| {
                    let names: Vec<&str> = $name::ALL.iter().map(|x| x.as_str()).collect();
                    format!("unknown {} '{s}'; expected one of {}", $what, names.join(", "))
                })
            }
        }

        text_column!([] $name);

        impl<'q, DB: sqlx::Database> sqlx::Encode<'q, DB> for $name
        where
            &'q str: sqlx::Encode<'q, DB>,
        {
            fn encode_by_ref(
                &self,
                buf: &mut <DB as sqlx::Database>::ArgumentBuffer<'q>,
            ) -> Result<sqlx::encode::IsNull, sqlx::error::BoxDynError> {
                <&'q str as sqlx::Encode<'q, DB>>::encode(self.as_str(), buf)
            }
        }

        impl<'r, DB: sqlx::Database> sqlx::Decode<'r, DB> for $name
        where
            &'r str: sqlx::Decode<'r, DB>,
        {
            fn decode(
                value: <DB as sqlx::Database>::ValueRef<'r>,
            ) -> Result<Self, sqlx::error::BoxDynError> {
                let name = <&'r str as sqlx::Decode<'r, DB>>::decode(value)?;
                Ok(name.parse::<$name>()?)
            }
        }
    };
}

/// A JSON document in a TEXT column of either engine, parsed once where its row is read. (sqlx's own
/// `Json` wants Postgres's `json` type; these columns are TEXT on both engines.) Written as
/// `value.to_string()`; a stored document that does not parse fails the query instead of reading as
/// null.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
#[serde(transparent)]
pub struct JsonText<T>(pub T);

impl<T> std::ops::Deref for JsonText<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.0
    }
}

text_column!([T] JsonText<T>);

impl<'r, T: serde::de::DeserializeOwned, DB: sqlx::Database> sqlx::Decode<'r, DB> for JsonText<T>
where
    &'r str: sqlx::Decode<'r, DB>,
{
    fn decode(
        value: <DB as sqlx::Database>::ValueRef<'r>,
    ) -> Result<Self, sqlx::error::BoxDynError> {
        let text = <&'r str as sqlx::Decode<'r, DB>>::decode(value)?;
        Ok(JsonText(serde_json::from_str(text)?))
    }
}

pub mod artifacts;
pub mod datasets;
pub mod jobs;
pub mod models;
pub mod platforms;
pub mod runs;
pub mod studies;

/// Wall-clock time in unix milliseconds (lease arithmetic). On several machines their clocks must
/// agree to well under a lease (NTP does): a lease is written with one machine's clock and compared
/// with another's.
pub fn now_ms() -> i64 {
    chrono::Utc::now().timestamp_millis()
}

/// Wall-clock time as RFC 3339 UTC with milliseconds (stored timestamps).
pub fn now_rfc3339() -> String {
    chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("cannot create data directory {path}: {source}")]
    DataDir {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("database error: {0}")]
    Database(#[from] sqlx::Error),
    #[error("migration failed: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("{0}")]
    Location(String),
    /// A write of a job's own work (through `Store::fenced`) after its lease passed to another worker.
    #[error("job {job_id}: this worker no longer holds its lease; nothing was written")]
    LeaseLost { job_id: String },
}

/// Which database engine holds the store.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Engine {
    Sqlite,
    Postgres,
}

/// Where the store lives: the `--store` value. Empty or `sqlite` is the embedded file under the data
/// directory; `postgres://...` (or `postgresql://...`) a shared server.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    Sqlite,
    Postgres(String),
}

impl Location {
    pub fn parse(value: Option<&str>) -> Result<Location, StoreError> {
        match value.map(str::trim) {
            None | Some("") | Some("sqlite") => Ok(Location::Sqlite),
            Some(url) if url.starts_with("postgres://") || url.starts_with("postgresql://") => {
                Ok(Location::Postgres(url.to_string()))
            }
            Some(other) => Err(StoreError::Location(format!(
                "--store must be 'sqlite' or a postgres://user@host/database URL, got '{}'",
                redact(other)
            ))),
        }
    }
}

/// A URL fit for messages and logs: the password, if any, replaced by `***`.
pub fn redact(url: &str) -> String {
    let Some(scheme_end) = url.find("://").map(|i| i + 3) else {
        return url.to_string();
    };
    let rest = &url[scheme_end..];
    let authority_end = rest.find('/').unwrap_or(rest.len());
    match rest[..authority_end].rfind('@') {
        Some(at) => match rest[..at].find(':') {
            Some(colon) => format!(
                "{}{}:***{}",
                &url[..scheme_end],
                &rest[..colon],
                &rest[at..]
            ),
            None => url.to_string(),
        },
        None => url.to_string(),
    }
}

#[derive(Debug, Clone)]
pub(crate) enum Pool {
    Sqlite(SqlitePool),
    Postgres(PgPool),
}

/// A write transaction on either engine (see `on_tx!`).
pub(crate) enum Tx {
    Sqlite(sqlx::Transaction<'static, Sqlite>),
    Postgres(sqlx::Transaction<'static, Postgres>),
}

impl Tx {
    pub(crate) fn engine(&self) -> Engine {
        match self {
            Tx::Sqlite(_) => Engine::Sqlite,
            Tx::Postgres(_) => Engine::Postgres,
        }
    }

    pub(crate) async fn commit(self) -> Result<(), StoreError> {
        match self {
            Tx::Sqlite(t) => t.commit().await?,
            Tx::Postgres(t) => t.commit().await?,
        }
        Ok(())
    }
}

/// The lease a job's own writes are checked against (see `Store::fenced`).
#[derive(Debug)]
struct Fence {
    job_id: String,
    owner: String,
    attempt: i64,
}

/// Handle to the store; cheap to clone (a pool inside).
#[derive(Debug, Clone)]
pub struct Store {
    pool: Pool,
    data_dir: PathBuf,
    artifacts: artifacts::Artifacts,
    fence: Option<Arc<Fence>>,
}

pub const DATABASE_FILE: &str = "seakeep.db";

/// Postgres connections per process: a worker holds one at a time per job (plus its heartbeat), an
/// API node a few per concurrent request; 8 is SQLite's pool size too.
const PG_MAX_CONNECTIONS: u32 = 8;
/// How long a query waits for a connection. Short, so that a database that went away shows in
/// `/readyz` and in a worker's heartbeat within seconds rather than sqlx's default 30 s.
const PG_ACQUIRE_TIMEOUT: Duration = Duration::from_secs(5);

/// A row type read whole from one table (`SELECT COLUMNS FROM TABLE`) by id, the key every table has
/// and the cursor of its pages.
pub(crate) trait Table:
    for<'r> sqlx::FromRow<'r, sqlx::sqlite::SqliteRow>
    + for<'r> sqlx::FromRow<'r, sqlx::postgres::PgRow>
    + Send
    + Unpin
{
    const TABLE: &'static str;
    /// The select list, in the order the row's fields are read.
    const COLUMNS: &'static str;
}

impl Store {
    /// The row `sql` (one parameter, $1 = `value`) returns, if any.
    async fn optional_row<R: Table>(
        &self,
        sql: &str,
        value: &str,
    ) -> Result<Option<R>, StoreError> {
        Ok(on_pool!(self, |p| sqlx::query_as(sql)
            .bind(value)
            .fetch_optional(p)
            .await?))
    }

    /// The row with this id, if any.
    pub(crate) async fn by_id<R: Table>(&self, id: &str) -> Result<Option<R>, StoreError> {
        let sql = format!("SELECT {} FROM {} WHERE id = $1", R::COLUMNS, R::TABLE);
        self.optional_row(&sql, id).await
    }

    /// The row with this id or, failing that, the newest with this name (OIP clients address models
    /// and platforms by name).
    pub(crate) async fn by_id_or_name<R: Table>(&self, key: &str) -> Result<Option<R>, StoreError> {
        let sql = format!(
            "SELECT {} FROM {} WHERE id = $1 OR name = $1 ORDER BY (id = $1) DESC, id DESC LIMIT 1",
            R::COLUMNS,
            R::TABLE
        );
        self.optional_row(&sql, key).await
    }

    /// The rows for which `condition` (SQL on the one parameter $1, with its ORDER BY) holds of `value`.
    pub(crate) async fn rows_where<R: Table>(
        &self,
        condition: &str,
        value: &str,
    ) -> Result<Vec<R>, StoreError> {
        let sql = format!("SELECT {} FROM {} WHERE {condition}", R::COLUMNS, R::TABLE);
        Ok(on_pool!(self, |p| sqlx::query_as(&sql)
            .bind(value)
            .fetch_all(p)
            .await?))
    }

    /// Deletes the row with this id and returns it (none: nothing was deleted).
    pub(crate) async fn delete_by_id<R: Table>(&self, id: &str) -> Result<Option<R>, StoreError> {
        let sql = format!(
            "DELETE FROM {} WHERE id = $1 RETURNING {}",
            R::TABLE,
            R::COLUMNS
        );
        self.optional_row(&sql, id).await
    }

    /// A page of the table newest first: at most `limit` rows, with ids below the cursor `before`.
    pub(crate) async fn page<R: Table>(
        &self,
        limit: i64,
        before: Option<&str>,
    ) -> Result<Vec<R>, StoreError> {
        let sql = format!(
            "SELECT {} FROM {} WHERE ($1 IS NULL OR id < $1) ORDER BY id DESC LIMIT $2",
            R::COLUMNS,
            R::TABLE
        );
        Ok(on_pool!(self, |p| sqlx::query_as(&sql)
            .bind(before)
            .bind(limit)
            .fetch_all(p)
            .await?))
    }
}

impl Store {
    /// Opens (creating if needed) the SQLite store in `data_dir` and applies pending migrations.
    pub async fn open(data_dir: &Path) -> Result<Store, StoreError> {
        create_data_dir(data_dir)?;
        let db_path = data_dir.join(DATABASE_FILE);
        let url = format!("sqlite://{}", db_path.display());
        let options = SqliteConnectOptions::from_str(&url)?
            .create_if_missing(true)
            // WAL: readers (dashboards, metric polls) never block the writer (training progress).
            .journal_mode(SqliteJournalMode::Wal)
            // NORMAL is durable across process crashes in WAL mode; only an OS crash can lose the last commits.
            .synchronous(SqliteSynchronous::Normal)
            .foreign_keys(true)
            .busy_timeout(Duration::from_secs(5));
        let pool = SqlitePoolOptions::new()
            .max_connections(8)
            .connect_with(options)
            .await?;
        sqlx::migrate!("./migrations").run(&pool).await?;
        Ok(Store {
            pool: Pool::Sqlite(pool),
            data_dir: data_dir.to_path_buf(),
            artifacts: artifacts::Artifacts::local(data_dir),
            fence: None,
        })
    }

    /// Opens the store at `location`, with datasets and checkpoints under `data_dir` (on Postgres, a
    /// directory every node reaches: the database holds paths relative to it).
    pub async fn connect(location: &Location, data_dir: &Path) -> Result<Store, StoreError> {
        let url = match location {
            Location::Sqlite => return Store::open(data_dir).await,
            Location::Postgres(url) => url,
        };
        create_data_dir(data_dir)?;
        let options = PgConnectOptions::from_str(url)?;
        let pool = PgPoolOptions::new()
            .max_connections(PG_MAX_CONNECTIONS)
            .acquire_timeout(PG_ACQUIRE_TIMEOUT)
            .connect_with(options)
            .await?;
        sqlx::migrate!("./migrations/postgres").run(&pool).await?;
        Ok(Store {
            pool: Pool::Postgres(pool),
            data_dir: data_dir.to_path_buf(),
            artifacts: artifacts::Artifacts::local(data_dir),
            fence: None,
        })
    }

    /// Opens an existing SQLite store for reading only (no migrations, no writes): for tools such as
    /// `seakeep plot` that read a live server's data directory beside it.
    pub async fn open_read_only(data_dir: &Path) -> Result<Store, StoreError> {
        let db_path = data_dir.join(DATABASE_FILE);
        let url = format!("sqlite://{}", db_path.display());
        let options = SqliteConnectOptions::from_str(&url)?
            .read_only(true)
            .busy_timeout(Duration::from_secs(5));
        let pool = SqlitePoolOptions::new()
            .max_connections(1)
            .connect_with(options)
            .await?;
        Ok(Store {
            pool: Pool::Sqlite(pool),
            data_dir: data_dir.to_path_buf(),
            artifacts: artifacts::Artifacts::local(data_dir),
            fence: None,
        })
    }

    pub fn engine(&self) -> Engine {
        match self.pool {
            Pool::Sqlite(_) => Engine::Sqlite,
            Pool::Postgres(_) => Engine::Postgres,
        }
    }

    /// Whether other processes may run jobs from this store at the same time (a shared database):
    /// then a running job may be another machine's, never an orphan of ours.
    pub fn is_shared(&self) -> bool {
        self.engine() == Engine::Postgres
    }

    /// The SQLite pool, for tests and tools that read SQLite's own pragmas; `None` on Postgres.
    pub fn sqlite_pool(&self) -> Option<&SqlitePool> {
        match &self.pool {
            Pool::Sqlite(p) => Some(p),
            Pool::Postgres(_) => None,
        }
    }

    /// The same store, with every write transaction first checking that `owner` still holds the lease
    /// of job `job_id` from its claim `attempt` (and, on Postgres, locking the job's row until the
    /// commit, so the reaper cannot requeue it half-way). A job's code writes through this handle: a
    /// worker that lost its lease (killed connection, long pause) gets `StoreError::LeaseLost` instead
    /// of writing over its successor's runs, metrics or models.
    pub fn fenced(&self, job_id: &str, owner: &str, attempt: i64) -> Store {
        Store {
            pool: self.pool.clone(),
            data_dir: self.data_dir.clone(),
            artifacts: self.artifacts.clone(),
            fence: Some(Arc::new(Fence {
                job_id: job_id.to_string(),
                owner: owner.to_string(),
                attempt,
            })),
        }
    }

    /// `write_tx` for the job updates guarded by a lease: `None` where this store's fence is lost (the
    /// update then reports `false`, as when its own lease check matches no row).
    pub(crate) async fn lease_guarded_tx(&self) -> Result<Option<Tx>, StoreError> {
        match self.write_tx().await {
            Err(StoreError::LeaseLost { .. }) => Ok(None),
            other => other.map(Some),
        }
    }

    /// A transaction that writes. On SQLite, BEGIN IMMEDIATE takes the write lock up front: a deferred
    /// transaction that reads first and writes later fails at once (SQLITE_BUSY, no busy-timeout wait)
    /// when another connection committed in between, which a worker's progress writes make likely. On
    /// Postgres, rows are locked where a transaction reads what it will change (`FOR UPDATE`).
    pub(crate) async fn write_tx(&self) -> Result<Tx, StoreError> {
        let mut tx = match &self.pool {
            Pool::Sqlite(p) => Tx::Sqlite(p.begin_with("BEGIN IMMEDIATE").await?),
            Pool::Postgres(p) => Tx::Postgres(p.begin().await?),
        };
        if let Some(fence) = &self.fence {
            let lock = match tx.engine() {
                Engine::Sqlite => "",
                Engine::Postgres => " FOR NO KEY UPDATE",
            };
            let sql = format!(
                "SELECT id FROM jobs WHERE id = $1 AND lease_owner = $2 AND attempts = $3 AND state = 'running'{lock}"
            );
            let held: Option<String> = on_tx!(&mut tx, |c| sqlx::query_scalar(&sql)
                .bind(&fence.job_id)
                .bind(&fence.owner)
                .bind(fence.attempt)
                .fetch_optional(c)
                .await?);
            if held.is_none() {
                return Err(StoreError::LeaseLost {
                    job_id: fence.job_id.clone(),
                });
            }
        }
        Ok(tx)
    }

    /// A write transaction for submissions (jobs, studies): the queue-depth check, the idempotency-key
    /// lookup and the insert must not interleave with another submission's. SQLite's single writer
    /// gives that; on Postgres a transaction-scoped advisory lock does.
    pub(crate) async fn submission_tx(&self) -> Result<Tx, StoreError> {
        let mut tx = self.write_tx().await?;
        if let Tx::Postgres(t) = &mut tx {
            sqlx::query("SELECT pg_advisory_xact_lock($1)")
                .bind(SUBMISSION_LOCK)
                .execute(&mut **t)
                .await?;
        }
        Ok(tx)
    }

    /// The data directory: SQLite's file, and the artifacts unless `with_artifacts` put them elsewhere.
    pub fn data_dir(&self) -> &Path {
        &self.data_dir
    }

    /// Where datasets, checkpoints and training state live (`--artifacts`).
    pub fn artifacts(&self) -> &artifacts::Artifacts {
        &self.artifacts
    }

    /// The same store with its artifacts elsewhere than the data directory.
    pub fn with_artifacts(mut self, artifacts: artifacts::Artifacts) -> Store {
        self.artifacts = artifacts;
        self
    }

    /// Readiness: the database answers a query.
    pub async fn ping(&self) -> Result<(), StoreError> {
        on_pool!(self, |p| sqlx::query_scalar::<_, i64>(
            "SELECT CAST(1 AS BIGINT)"
        )
        .fetch_one(p)
        .await?);
        Ok(())
    }

    /// Records this process's start; returns the row id.
    pub async fn record_start(&self) -> Result<i64, StoreError> {
        let sql = "INSERT INTO server_starts (started_at, version, git_rev, libtorch, pid) \
                   VALUES ($1, $2, $3, $4, $5) RETURNING id";
        Ok(on_pool!(self, |p| sqlx::query_scalar(sql)
            .bind(now_rfc3339())
            .bind(build_info::VERSION)
            .bind(build_info::GIT_REVISION)
            .bind(build_info::LIBTORCH_VERSION)
            .bind(i64::from(std::process::id()))
            .fetch_one(p)
            .await?))
    }

    /// How many times a server has started on this store.
    pub async fn start_count(&self) -> Result<i64, StoreError> {
        Ok(on_pool!(self, |p| sqlx::query_scalar(
            "SELECT COUNT(*) FROM server_starts"
        )
        .fetch_one(p)
        .await?))
    }

    pub async fn close(&self) {
        on_pool!(self, |p| p.close().await)
    }
}

/// Opens the store a node (API server or worker) was pointed at, with an error that names where.
pub async fn open_for_node(location: &Location, data_dir: &Path) -> anyhow::Result<Store> {
    use anyhow::Context;
    Store::connect(location, data_dir)
        .await
        .with_context(|| match location {
            Location::Sqlite => format!("opening the store in {}", data_dir.display()),
            Location::Postgres(url) => format!("opening the Postgres store {}", redact(url)),
        })
}

/// The key of the advisory lock that serialises submissions on Postgres (any fixed number unique to
/// this application; the bytes of "seakeep" read as a number).
const SUBMISSION_LOCK: i64 = 0x0073_6561_6b65_6570;

fn create_data_dir(data_dir: &Path) -> Result<(), StoreError> {
    std::fs::create_dir_all(data_dir).map_err(|source| StoreError::DataDir {
        path: data_dir.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passwords_never_reach_messages() {
        assert_eq!(
            redact("postgres://seakeep:s3cret@db.example:5432/seakeep"),
            "postgres://seakeep:***@db.example:5432/seakeep"
        );
        assert_eq!(redact("postgres://db/x"), "postgres://db/x");
        assert_eq!(redact("postgres://u@db/x"), "postgres://u@db/x");
    }

    #[test]
    fn store_locations() {
        assert_eq!(Location::parse(None).unwrap(), Location::Sqlite);
        assert_eq!(Location::parse(Some("sqlite")).unwrap(), Location::Sqlite);
        assert!(matches!(
            Location::parse(Some("postgresql://h/d")).unwrap(),
            Location::Postgres(_)
        ));
        let err = Location::parse(Some("mysql://u:pw@h/d"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("postgres://") && !err.contains("pw"), "{err}");
    }
}
