//! All SQL of the service, as free async functions over the pool.

pub mod datasets;
pub mod jobs;
pub mod reports;
pub mod robots;

use sqlx::SqlitePool;
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use std::path::Path;
use std::time::Duration;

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
        .min_connections(1)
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
