//! All SQL of the service, as free async functions over a [`Db`]: the embedded SQLite file
//! (the default) or a PostgreSQL server shared by many nodes (issue 14).
//!
//! Each query is one text for both dialects (`$1` parameters, `TRUE`/`FALSE`, `lower(name)` for
//! names compared without case); `with_pool!` compiles the code around it once per driver.
//! Where they differ, [`dialect`] holds the two spellings. The schemas are `migrations/sqlite`
//! and `migrations/postgres`; see the latter's header for the mapping.

pub mod archive;
pub mod audit;
pub mod backup;
pub mod copy;
pub mod datasets;
pub mod dialect;
mod durable;
pub mod jobs;
pub mod metrics;
pub mod notify;
pub mod reports;
pub mod robots;
pub mod storage;
#[doc(hidden)]
pub mod testing;
pub mod users;

use anyhow::Context;
use sqlx::postgres::{PgConnectOptions, PgPoolOptions};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{PgPool, SqlitePool};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicI64, Ordering};
use std::time::Duration;

/// The database of a service: both pools are cheap handles, cloned into every task.
#[derive(Clone, Debug)]
pub enum Db {
    Sqlite(SqlitePool),
    Postgres(PgPool),
}

/// Runs `$body` with `$p` bound to the pool of whichever database `$db` is. The body is compiled
/// once per driver, so one SQL text (and one row type) serves both.
macro_rules! with_pool {
    ($db:expr, $p:ident => $body:expr) => {
        match $db {
            $crate::db::Db::Sqlite($p) => $body,
            $crate::db::Db::Postgres($p) => $body,
        }
    };
}
pub(crate) use with_pool;

/// Like `with_pool!`, for a write that need not survive a power cut (a claim, a heartbeat,
/// progress): lost, it leaves the job as it was before it, which recovery already handles. On
/// SQLite it runs on one connection switched to `synchronous = NORMAL` for it, so it costs no
/// fsync of its own; the next durable commit (`synchronous = FULL`, every other write) syncs the
/// log with it. A process crash loses nothing either way, only a power cut may. `$c` is bound
/// to what the query runs on.
macro_rules! with_lax {
    ($db:expr, $c:ident => $body:expr) => {
        match $db {
            $crate::db::Db::Sqlite(p) => {
                let mut lax = $crate::db::Lax::acquire(p).await?;
                let out = {
                    let $c = lax.conn();
                    $body
                };
                lax.restore().await;
                out
            }
            $crate::db::Db::Postgres($c) => $body,
        }
    };
}
pub(crate) use with_lax;

/// A pooled SQLite connection at `synchronous = NORMAL` (see `with_lax!`). Unless `restore` set
/// it back to FULL, it is closed when dropped instead of going back to the pool, so no durable
/// write ever runs on it (a dropped future or a failed reset included).
pub(crate) struct Lax {
    conn: sqlx::pool::PoolConnection<sqlx::Sqlite>,
    restored: bool,
}

impl Lax {
    pub(crate) async fn acquire(p: &SqlitePool) -> sqlx::Result<Self> {
        let mut lax = Lax {
            conn: p.acquire().await?,
            restored: true,
        };
        lax.restored = false;
        sqlx::query("PRAGMA synchronous = NORMAL")
            .execute(&mut *lax.conn)
            .await?;
        Ok(lax)
    }

    pub(crate) fn conn(&mut self) -> &mut sqlx::SqliteConnection {
        &mut self.conn
    }

    pub(crate) async fn restore(&mut self) {
        let reset = sqlx::query("PRAGMA synchronous = FULL")
            .execute(&mut *self.conn)
            .await;
        self.restored = reset.is_ok();
    }
}

impl Drop for Lax {
    fn drop(&mut self) {
        if !self.restored {
            self.conn.close_on_drop();
        }
    }
}

/// The first row of a `RETURNING` statement. Such statements are read with `fetch_all`, never
/// `fetch_one`/`fetch_optional`: SQLite commits an autocommit statement only when it steps to
/// its end, and a statement dropped after its first row loses the commit's error. Seen on a
/// full disk: `INSERT ... RETURNING` answered a new id while the row was rolled back.
pub(crate) fn first<T>(rows: Vec<T>) -> Option<T> {
    rows.into_iter().next()
}

impl Db {
    pub async fn close(&self) {
        with_pool!(self, p => p.close().await)
    }
}

/// Where the database is: `--db` takes a file path (SQLite) or a `postgres://` URL.
#[derive(Clone, PartialEq, Eq)]
pub enum Location {
    File(PathBuf),
    Postgres(String),
}

/// A `--db` that names no database; the URL in it is masked.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LocationError {
    #[error("not a PostgreSQL URL ({reason}): {url}")]
    NotPostgres { reason: String, url: String },
    #[error("unknown database URL scheme in {0}: give a file path (SQLite) or a postgres:// URL")]
    UnknownScheme(String),
    #[error("the database path is empty")]
    Empty,
}

impl std::str::FromStr for Location {
    type Err = LocationError;

    fn from_str(s: &str) -> Result<Self, LocationError> {
        let t = s.trim();
        if t.starts_with("postgres://") || t.starts_with("postgresql://") {
            t.parse::<PgConnectOptions>()
                .map_err(|e| LocationError::NotPostgres {
                    reason: e.to_string(),
                    url: mask(t),
                })?;
            Ok(Location::Postgres(t.to_owned()))
        } else if t.contains("://") {
            Err(LocationError::UnknownScheme(mask(t)))
        } else if t.is_empty() {
            Err(LocationError::Empty)
        } else {
            Ok(Location::File(PathBuf::from(s)))
        }
    }
}

impl std::fmt::Display for Location {
    /// The path, or the URL with its password masked (this text goes to logs).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Location::File(p) => write!(f, "{}", p.display()),
            Location::Postgres(url) => f.write_str(&mask(url)),
        }
    }
}

impl std::fmt::Debug for Location {
    /// As `Display`: the password stays out of debug output too.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Location({self})")
    }
}

impl Location {
    /// Whether the database may already hold data: a file that exists, or any server.
    pub fn exists(&self) -> bool {
        match self {
            Location::File(p) => p.exists(),
            Location::Postgres(_) => true,
        }
    }
}

/// A URL with the password of its user part replaced by `***`.
fn mask(url: &str) -> String {
    let Some((scheme, rest)) = url.split_once("://") else {
        return url.to_owned();
    };
    let (auth, host) = match rest.rsplit_once('@') {
        Some(parts) => parts,
        None => return url.to_owned(),
    };
    match auth.split_once(':') {
        Some((user, _)) => format!("{scheme}://{user}:***@{host}"),
        None => url.to_owned(),
    }
}

/// When (ms) a write was last refused because the database was read-only.
static READONLY_SEEN_MS: AtomicI64 = AtomicI64::new(i64::MIN / 2);

/// For this long after a read-only refusal, released connections are closed, not pooled.
const READONLY_SETTLE_MS: i64 = 2_000;

/// What a database error means for a client or a worker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The disk (or the database's page limit) is full: `SQLITE_FULL`. Answered with 507.
    Full,
    /// Read-only, locked past the busy timeout, or no connection free in time:
    /// `SQLITE_READONLY`, `SQLITE_BUSY`, `SQLITE_LOCKED`, a pool timeout; also an I/O error or
    /// a file that cannot be opened (`SQLITE_IOERR`, `SQLITE_CANTOPEN`: a disk remounted
    /// read-only, a vanished mount). Answered with 503 and `Retry-After`; it passes by itself.
    Unavailable,
    /// Anything else (a bug, corruption): 500.
    Other,
}

// Primary SQLite result codes (the low byte of an extended code).
const SQLITE_BUSY: i64 = 5;
const SQLITE_LOCKED: i64 = 6;
const SQLITE_READONLY: i64 = 8;
const SQLITE_IOERR: i64 = 10;
const SQLITE_FULL: i64 = 13;
const SQLITE_CANTOPEN: i64 = 14;

/// Classifies a database error: by its SQLite result code, or by PostgreSQL's SQLSTATE. A
/// read-only refusal of SQLite is remembered, so the pool replaces its connections (see
/// `connect_sqlite`).
pub fn fault(e: &sqlx::Error) -> Fault {
    match e {
        sqlx::Error::PoolTimedOut | sqlx::Error::PoolClosed | sqlx::Error::Io(_) => {
            Fault::Unavailable
        }
        sqlx::Error::Database(db) => {
            if let Some(pg) = db.try_downcast_ref::<sqlx::postgres::PgDatabaseError>() {
                return pg_fault(pg.code());
            }
            let code = db.code().and_then(|c| c.parse::<i64>().ok()).unwrap_or(-1);
            match code & 0xff {
                SQLITE_FULL => Fault::Full,
                SQLITE_READONLY | SQLITE_IOERR | SQLITE_CANTOPEN => {
                    READONLY_SEEN_MS.fetch_max(now_ms(), Ordering::AcqRel);
                    Fault::Unavailable
                }
                SQLITE_BUSY | SQLITE_LOCKED => Fault::Unavailable,
                _ => Fault::Other,
            }
        }
        _ => Fault::Other,
    }
}

/// PostgreSQL's SQLSTATE classes: `53100` disk full is `Full`; the rest of class 53
/// (insufficient resources), 08 (connection), 57P (shutdown, cannot connect now), 40001/40P01
/// (serialization, deadlock), 55P03 (lock not available) and 25006 (a read-only transaction, a
/// standby) pass by themselves.
fn pg_fault(code: &str) -> Fault {
    match code {
        "53100" => Fault::Full,
        "40001" | "40P01" | "55P03" | "25006" => Fault::Unavailable,
        c if c.starts_with("53") || c.starts_with("08") || c.starts_with("57P") => {
            Fault::Unavailable
        }
        _ => Fault::Other,
    }
}

/// Opens and migrates the database `--db` names: a SQLite file (created if missing) or a
/// PostgreSQL database (which must exist; the schema is made on first start). Migrations are
/// checked by sqlx at every start: a changed one is refused.
pub async fn connect(at: &Location) -> anyhow::Result<Db> {
    match at {
        Location::File(path) => connect_sqlite(path).await.map(Db::Sqlite),
        Location::Postgres(url) => connect_postgres(url)
            .await
            .with_context(|| format!("opening the PostgreSQL database {}", mask(url)))
            .map(Db::Postgres),
    }
}

/// Connections one process keeps to PostgreSQL at most: an API node's requests and its worker's
/// writes share them, and the LISTEN of `db::notify` holds one of them.
const PG_CONNECTIONS: u32 = 16;

async fn connect_postgres(url: &str) -> anyhow::Result<PgPool> {
    let opts: PgConnectOptions = url.parse()?;
    let pool = PgPoolOptions::new()
        .max_connections(PG_CONNECTIONS)
        .min_connections(0)
        .acquire_timeout(Duration::from_secs(10))
        .connect_with(opts)
        .await?;
    // Nodes starting together: sqlx holds an advisory lock while it migrates.
    sqlx::migrate!("./migrations/postgres").run(&pool).await?;
    Ok(pool)
}

/// Opens (creating if missing) and migrates a SQLite file.
///
/// WAL is set explicitly; `synchronous = FULL` so that a 201/202 means the row survives a power
/// cut, not only a process crash (NORMAL in WAL mode may lose the last commits on power loss).
async fn connect_sqlite(path: &Path) -> anyhow::Result<SqlitePool> {
    let opts = SqliteConnectOptions::new()
        .filename(path)
        .create_if_missing(true)
        .journal_mode(SqliteJournalMode::Wal)
        .synchronous(SqliteSynchronous::Full)
        .busy_timeout(Duration::from_secs(10))
        .foreign_keys(true);
    let pool = SqlitePoolOptions::new()
        .max_connections(8)
        // A connection opened while the file was read-only stays read-only, and so does every
        // connection this process opens while another one is still open (SQLite shares its
        // lock and shared-memory state per file). So once a write was refused as read-only,
        // connections older than that refusal are not reused, and while refusals keep coming
        // none goes back to the pool: at the first moment none is open, the next one opens
        // the file afresh, and the service writes again by itself once the file or its disk
        // is writable again.
        .min_connections(0)
        .before_acquire(|_conn, meta| {
            Box::pin(async move {
                let opened = now_ms() - meta.age.as_millis() as i64;
                Ok(opened > READONLY_SEEN_MS.load(Ordering::Acquire))
            })
        })
        .after_release(|_conn, _meta| {
            Box::pin(async move {
                Ok(now_ms() - READONLY_SEEN_MS.load(Ordering::Acquire) > READONLY_SETTLE_MS)
            })
        })
        .connect_with(opts)
        .await?;
    sqlx::migrate!("./migrations/sqlite").run(&pool).await?;
    Ok(pool)
}

pub async fn ping(db: &Db) -> sqlx::Result<()> {
    with_pool!(db, p => sqlx::query("SELECT 1").execute(p).await.map(|_| ()))
}

pub use dialect::{integrity_check, journal_mode};

/// A new public id: a UUIDv7 (time-ordered; within this process strictly increasing), as the
/// lowercase hyphenated text the tables store.
pub fn new_uid() -> String {
    uuid::Uuid::now_v7().to_string()
}

/// Milliseconds since the Unix epoch, the unit of lease expiry.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use sqlx::migrate::Migrator;

    #[test]
    fn postgres_error_codes_map_to_the_faults_sqlite_codes_do() {
        assert_eq!(pg_fault("53100"), Fault::Full, "disk full: 507");
        for transient in [
            "53200", "53300", "08006", "57P01", "57P03", "40001", "40P01", "55P03", "25006",
        ] {
            assert_eq!(pg_fault(transient), Fault::Unavailable, "{transient}");
        }
        for bug in ["42P01", "23505", "22P02", "XX000"] {
            assert_eq!(pg_fault(bug), Fault::Other, "{bug}");
        }
    }

    #[test]
    fn db_takes_a_file_or_a_postgres_url_and_never_prints_a_password() {
        assert_eq!(
            "kincal.db".parse::<Location>().unwrap(),
            Location::File("kincal.db".into())
        );
        let url: Location = "postgres://kincal:s3cret@db.plant:5432/kincal"
            .parse()
            .unwrap();
        assert!(matches!(url, Location::Postgres(_)));
        assert_eq!(
            url.to_string(),
            "postgres://kincal:***@db.plant:5432/kincal"
        );
        assert!(!format!("{url:?}").contains("s3cret"));
        let e = "mysql://x@y/z".parse::<Location>().unwrap_err().to_string();
        assert!(e.contains("postgres://"), "{e}");
        let e = "postgres://u:pw@h:notaport/d"
            .parse::<Location>()
            .unwrap_err()
            .to_string();
        assert!(!e.contains("pw"), "{e}");
        assert!("".parse::<Location>().is_err());
    }

    /// A database made by the migrations before 0006 gets public ids: UUIDv7s whose time is
    /// the row's `created_at`, the stored requests of jobs whose dataset exists name it by its
    /// UUID, and the jobs' AUTOINCREMENT counter survives the table rebuild.
    #[tokio::test]
    async fn migration_0006_gives_existing_rows_time_ordered_uuids() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("old.db");
        let opts = SqliteConnectOptions::new()
            .filename(&path)
            .create_if_missing(true);
        let old = SqlitePoolOptions::new().connect_with(opts).await.unwrap();
        let mut before: Migrator = sqlx::migrate!("./migrations/sqlite");
        before.migrations = before
            .migrations
            .iter()
            .filter(|m| m.version < 6)
            .cloned()
            .collect::<Vec<_>>()
            .into();
        before.run(&old).await.unwrap();
        for (name, at) in [
            ("a", "2026-01-02T03:04:05.678Z"),
            ("b", "2026-03-04T05:06:07.890Z"),
        ] {
            sqlx::query(
                "INSERT INTO datasets (name, kind, points, joints, csv, created_at)
                 VALUES (?, '3d', 1, 6, x'00', ?)",
            )
            .bind(name)
            .bind(at)
            .execute(&old)
            .await
            .unwrap();
        }
        // Job 1 of dataset 1 (kept), job 2 of dataset 2 (deleted below), job 3 deleted: the
        // counter is at 3.
        for (ds, status) in [(1, "queued"), (2, "succeeded"), (1, "failed")] {
            sqlx::query(
                "INSERT INTO jobs (dataset_id, status, request, robot, seed, created_at)
                 VALUES (?1, ?2, json_object('dataset_id', ?1, 'robot', 'HP20D'), '{}', 7,
                         '2026-05-06T07:08:09.012Z')",
            )
            .bind(ds)
            .bind(status)
            .execute(&old)
            .await
            .unwrap();
        }
        sqlx::query("DELETE FROM jobs WHERE id = 3")
            .execute(&old)
            .await
            .unwrap();
        sqlx::query("DELETE FROM datasets WHERE id = 2")
            .execute(&old)
            .await
            .unwrap();
        old.close().await;

        let db = connect(&Location::File(path.clone())).await.unwrap();
        let Db::Sqlite(pool) = db.clone() else {
            unreachable!("a file is SQLite")
        };
        let uid: String = sqlx::query_scalar("SELECT uid FROM datasets WHERE id = 1")
            .fetch_one(&pool)
            .await
            .unwrap();
        let u = uuid::Uuid::parse_str(&uid).unwrap();
        assert_eq!(u.get_version_num(), 7, "{uid}");
        assert_eq!(u.get_variant(), uuid::Variant::RFC4122, "{uid}");
        let (secs, nanos) = u.get_timestamp().unwrap().to_unix();
        // 2026-01-02T03:04:05.678Z
        assert_eq!((secs, nanos / 1_000_000), (1_767_323_045, 678), "{uid}");

        let jobs: Vec<(i64, String, String, Option<String>, String)> =
            sqlx::query_as("SELECT id, uid, kind, dataset_uid, request FROM jobs ORDER BY id")
                .fetch_all(&pool)
                .await
                .unwrap();
        assert_eq!(jobs.len(), 2);
        assert!(jobs.iter().all(|j| j.2 == "calibrate"));
        assert_eq!(jobs[0].3.as_deref(), Some(uid.as_str()));
        let req: serde_json::Value = serde_json::from_str(&jobs[0].4).unwrap();
        assert_eq!(
            req["dataset_id"],
            uid.as_str(),
            "a queued job names its dataset by UUID"
        );
        assert_eq!(jobs[1].3, None, "its dataset was deleted");
        assert_ne!(jobs[0].1, jobs[1].1);
        let j: String = jobs[0].1.clone();
        assert_eq!(uuid::Uuid::parse_str(&j).unwrap().get_version_num(), 7);

        // The counter: a new job gets id 4, not 3.
        let ds = datasets::insert(
            &db,
            datasets::NewDataset {
                name: "c",
                kind: "3d",
                points: 1,
                joints: 6,
                csv: b"x",
                owner: None,
            },
        )
        .await
        .unwrap();
        assert!(ds.uid > uid, "a new id sorts after the old ones");
        let new = jobs::NewJob {
            kind: jobs::JobKind::Calibrate,
            dataset_id: Some(ds.id),
            validation_dataset_id: None,
            request: "{}",
            robot: "{}",
            seed: 1,
            owner: None,
        };
        let jobs::Submitted::Queued(id, _) = jobs::insert(
            &db,
            new,
            jobs::QueueQuota {
                total: 10,
                per_user: 10,
            },
        )
        .await
        .unwrap() else {
            panic!("not queued");
        };
        assert_eq!(id, 4);
        // A dataset cannot be stored without a public id, nor a calibration without a dataset.
        let no_uid = sqlx::query(
            "INSERT INTO datasets (name, kind, points, joints, csv) VALUES ('d', '3d', 1, 6, x'00')",
        )
        .execute(&pool)
        .await;
        assert!(no_uid.is_err());
        let no_dataset = sqlx::query(
            "INSERT INTO jobs (uid, kind, request, robot, seed) VALUES ('x', 'calibrate', '{}', '{}', 1)",
        )
        .execute(&pool)
        .await;
        assert!(no_dataset.is_err());
    }
}
