//! Every place where SQLite and PostgreSQL spell a statement differently, each once. The rest
//! of `db/` is one text for both (`$1` parameters, `TRUE`/`FALSE`, `lower(name)` for names
//! compared without case), compiled once per driver by `with_pool!`.
//!
//! Beside these: `connect` opens either engine, `notify` is PostgreSQL's alone (SQLite has no
//! channel between processes), and `copy` reads a SQLite file into a PostgreSQL database.

use super::Db;
use sqlx::{Executor, Pool};

/// The SQL dialect of a [`Db`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dialect {
    Sqlite,
    Postgres,
}

impl Db {
    pub fn dialect(&self) -> Dialect {
        match self {
            Db::Sqlite(_) => Dialect::Sqlite,
            Db::Postgres(_) => Dialect::Postgres,
        }
    }

    /// `text` with `{NOW}` replaced by this dialect's current time (the one spelling that
    /// differs in most statements).
    pub(crate) fn sql(&self, text: &str) -> sqlx::AssertSqlSafe<String> {
        sqlx::AssertSqlSafe(text.replace("{NOW}", self.dialect().now()))
    }
}

impl Dialect {
    /// The current UTC time, as the ISO-8601 text with milliseconds every table stores
    /// (on PostgreSQL a function of migration 0001).
    pub fn now(self) -> &'static str {
        match self {
            Dialect::Sqlite => "strftime('%Y-%m-%dT%H:%M:%fZ', 'now')",
            Dialect::Postgres => "kincal_now()",
        }
    }

    /// The same text for the time `$1` seconds (a float) before now.
    pub fn seconds_ago(self) -> &'static str {
        match self {
            Dialect::Sqlite => "strftime('%Y-%m-%dT%H:%M:%fZ', 'now', printf('-%.3f seconds', $1))",
            Dialect::Postgres => {
                "to_char(clock_timestamp() AT TIME ZONE 'UTC' - make_interval(secs => $1),
                         'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"')"
            }
        }
    }

    /// The seconds (a float) from the stored time in column `from` to the one in `to`.
    pub fn seconds_between(self, from: &str, to: &str) -> String {
        match self {
            Dialect::Sqlite => format!("((julianday({to}) - julianday({from})) * 86400.0)"),
            Dialect::Postgres => format!(
                "CAST(EXTRACT(EPOCH FROM (CAST({to} AS timestamptz) - CAST({from} AS timestamptz))) AS DOUBLE PRECISION)"
            ),
        }
    }

    /// How a transaction that writes begins: SQLite takes its one write lock at once (waiting
    /// out the busy timeout), so a read in it cannot go stale before the write.
    pub fn begin_write(self) -> &'static str {
        match self {
            Dialect::Sqlite => "BEGIN IMMEDIATE",
            Dialect::Postgres => "BEGIN",
        }
    }

    /// PostgreSQL only: the lock that serialises the writes whose checks read other rows (the
    /// dataset and queue quotas, a job's dataset against its deletion, the last active admin),
    /// held to the end of the transaction. Under READ COMMITTED two such inserts could
    /// otherwise both see room for one. SQLite has one writer at a time already.
    pub fn quota_lock(self) -> Option<&'static str> {
        match self {
            Dialect::Sqlite => None,
            Dialect::Postgres => Some("SELECT pg_advisory_xact_lock(7243001)"),
        }
    }

    /// The row a claim picks: the oldest queued job. On PostgreSQL it is locked and rows other
    /// claims hold are skipped (`FOR UPDATE SKIP LOCKED`), so workers on many nodes never wait
    /// for each other nor take one job twice. SQLite has one writer at a time and no row locks:
    /// there the `status = 'queued'` check of the claim's own statement is the guard.
    pub fn claim_head(self) -> &'static str {
        match self {
            Dialect::Sqlite => "SELECT id FROM jobs WHERE status = 'queued' ORDER BY id LIMIT 1",
            Dialect::Postgres => {
                "SELECT id FROM jobs WHERE status = 'queued' ORDER BY id LIMIT 1 FOR UPDATE SKIP LOCKED"
            }
        }
    }

    /// The conflict target of an account's name: SQLite's name column is UNIQUE COLLATE
    /// NOCASE, PostgreSQL's unique index is on `lower(name)`.
    pub fn user_name_conflict(self) -> &'static str {
        match self {
            Dialect::Sqlite => "(name)",
            Dialect::Postgres => "(lower(name))",
        }
    }

    /// The bytes the database holds, one BIGINT. SQLite: its live pages (`page_count -
    /// freelist_count`), so deleted rows stop counting at once. PostgreSQL:
    /// `pg_database_size`, the files of the whole database; rows deleted there count until
    /// autovacuum frees their space for reuse (it does not shrink the files), so a quota on
    /// PostgreSQL is best set with that headroom.
    pub fn used_bytes(self) -> &'static str {
        match self {
            Dialect::Sqlite => {
                "SELECT MAX(0, (SELECT page_count FROM pragma_page_count())
                               - (SELECT freelist_count FROM pragma_freelist_count()))
                        * (SELECT page_size FROM pragma_page_size())"
            }
            Dialect::Postgres => "SELECT pg_database_size(current_database())",
        }
    }

    /// Whether the database tells other processes of a change (PostgreSQL's LISTEN/NOTIFY,
    /// see `db::notify`). Without it, processes sharing a SQLite file find each other's jobs
    /// by polling.
    pub fn notifies(self) -> bool {
        self == Dialect::Postgres
    }
}

/// Begins a transaction for a write whose check reads other rows: the dialect's
/// [`begin_write`](Dialect::begin_write), then its [`quota_lock`](Dialect::quota_lock).
pub(crate) async fn begin_checked_write<DB: sqlx::Database>(
    dialect: Dialect,
    pool: &Pool<DB>,
) -> sqlx::Result<sqlx::Transaction<'static, DB>>
where
    for<'c> &'c mut DB::Connection: Executor<'c, Database = DB>,
{
    let mut tx = pool.begin_with(dialect.begin_write()).await?;
    if let Some(lock) = dialect.quota_lock() {
        tx.execute(lock).await?;
    }
    Ok(tx)
}

/// `PRAGMA integrity_check` of a SQLite file: "ok" when it is sound. `None` on PostgreSQL,
/// which checks its own pages with its checksums; nothing here stands for that.
pub async fn integrity_check(db: &Db) -> sqlx::Result<Option<String>> {
    match db {
        Db::Sqlite(p) => sqlx::query_scalar("PRAGMA integrity_check")
            .fetch_one(p)
            .await
            .map(Some),
        Db::Postgres(_) => Ok(None),
    }
}

/// SQLite's journal mode (`wal`, set by `connect`). `None` on PostgreSQL, whose durability is
/// the server's (fsync, its own WAL).
pub async fn journal_mode(db: &Db) -> sqlx::Result<Option<String>> {
    match db {
        Db::Sqlite(p) => sqlx::query_scalar("PRAGMA journal_mode")
            .fetch_one(p)
            .await
            .map(Some),
        Db::Postgres(_) => Ok(None),
    }
}
