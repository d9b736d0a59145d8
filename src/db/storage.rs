//! Storage quotas and retention: how much the database holds, and the sweep of old jobs.

use super::Db;
use std::time::Duration;

/// Bytes the database holds. SQLite: its live pages (`page_count - freelist_count`), so
/// deleted rows stop counting at once. PostgreSQL: `pg_database_size`, the files of the whole
/// database; rows deleted there count until autovacuum frees their space for reuse (it does not
/// shrink the files), so a quota on PostgreSQL is best set with that headroom.
pub async fn used_bytes(db: &Db) -> sqlx::Result<u64> {
    match db {
        Db::Sqlite(p) => {
            let (pages, free, size): (i64, i64, i64) = sqlx::query_as(
                "SELECT (SELECT page_count FROM pragma_page_count()),
                        (SELECT freelist_count FROM pragma_freelist_count()),
                        (SELECT page_size FROM pragma_page_size())",
            )
            .fetch_one(p)
            .await?;
            Ok(((pages - free).max(0) as u64) * size.max(0) as u64)
        }
        Db::Postgres(p) => {
            let bytes: i64 = sqlx::query_scalar("SELECT pg_database_size(current_database())")
                .fetch_one(p)
                .await?;
            Ok(bytes.max(0) as u64)
        }
    }
}

/// `Some(reason)` when storing `incoming` more bytes would take the database past
/// `max_bytes` (`None`: no limit). Checked before new data is accepted, never before a
/// result is written, so a job that was accepted can always finish.
pub async fn over_quota(
    db: &Db,
    incoming: u64,
    max_bytes: Option<u64>,
) -> sqlx::Result<Option<String>> {
    let Some(max) = max_bytes else {
        return Ok(None);
    };
    let used = used_bytes(db).await?;
    Ok((used.saturating_add(incoming) > max).then(|| {
        format!(
            "the database holds {:.1} MB and this would take it past its limit of {:.1} MB \
             (--max-db-mb); nothing was stored. Delete datasets or finished jobs to make room",
            used as f64 / 1e6,
            max as f64 / 1e6
        )
    }))
}

/// Deletes finished jobs (succeeded, failed, cancelled) that finished more than `age` ago,
/// with their results; returns how many.
pub async fn delete_finished_before(db: &Db, age: Duration) -> sqlx::Result<u64> {
    // The cut-off is the stored text of now minus `age`, as each dialect spells it.
    let done = match db {
        Db::Sqlite(p) => sqlx::query(
            "DELETE FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled')
               AND finished_at IS NOT NULL
               AND finished_at < strftime('%Y-%m-%dT%H:%M:%fZ', 'now', $1)",
        )
        .bind(format!("-{:.3} seconds", age.as_secs_f64()))
        .execute(p)
        .await
        .map(|d| d.rows_affected()),
        Db::Postgres(p) => sqlx::query(
            "DELETE FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled')
               AND finished_at IS NOT NULL
               AND finished_at < to_char(clock_timestamp() AT TIME ZONE 'UTC'
                                         - make_interval(secs => $1),
                                         'YYYY-MM-DD\"T\"HH24:MI:SS.MS\"Z\"')",
        )
        .bind(age.as_secs_f64())
        .execute(p)
        .await
        .map(|d| d.rows_affected()),
    };
    super::jobs::wrote(done)
}
