//! All SQL of the service, as free async functions over the pool.

pub mod audit;
pub mod datasets;
pub mod jobs;
pub mod reports;
pub mod robots;
pub mod storage;
pub mod users;

use sqlx::SqlitePool;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use std::path::Path;
use std::sync::atomic::{AtomicI64, Ordering};
use std::time::Duration;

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

/// Classifies a database error by its SQLite result code. A read-only refusal is remembered,
/// so the pool replaces its connections (see `connect`).
pub fn fault(e: &sqlx::Error) -> Fault {
    match e {
        sqlx::Error::PoolTimedOut => Fault::Unavailable,
        sqlx::Error::Database(db) => {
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

/// Opens (creating if missing) and migrates the database.
///
/// WAL is set explicitly; `synchronous = FULL` so that a 201/202 means the row survives a power
/// cut, not only a process crash (NORMAL in WAL mode may lose the last commits on power loss).
pub async fn connect(path: &Path) -> anyhow::Result<SqlitePool> {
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
    sqlx::migrate!("./migrations").run(&pool).await?;
    Ok(pool)
}

/// `PRAGMA integrity_check`; "ok" when the file is sound.
pub async fn integrity_check(pool: &SqlitePool) -> sqlx::Result<String> {
    sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_one(pool)
        .await
}

pub async fn ping(pool: &SqlitePool) -> sqlx::Result<()> {
    sqlx::query("SELECT 1").execute(pool).await.map(|_| ())
}

/// Milliseconds since the Unix epoch, the unit of lease expiry.
pub fn now_ms() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as i64)
}
