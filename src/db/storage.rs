//! Storage quotas and retention: how much the database holds, and the sweep of old jobs.

use sqlx::SqlitePool;
use std::time::Duration;

/// Bytes the database's live pages take (`page_count - freelist_count` pages): deleted rows
/// free their pages for reuse, so they stop counting at once.
pub async fn used_bytes(pool: &SqlitePool) -> sqlx::Result<u64> {
    let (pages, free, size): (i64, i64, i64) = sqlx::query_as(
        "SELECT (SELECT page_count FROM pragma_page_count()),
                (SELECT freelist_count FROM pragma_freelist_count()),
                (SELECT page_size FROM pragma_page_size())",
    )
    .fetch_one(pool)
    .await?;
    Ok(((pages - free).max(0) as u64) * size.max(0) as u64)
}

/// `Some(reason)` when storing `incoming` more bytes would take the database past
/// `max_bytes` (`None`: no limit). Checked before new data is accepted, never before a
/// result is written, so a job that was accepted can always finish.
pub async fn over_quota(
    pool: &SqlitePool,
    incoming: u64,
    max_bytes: Option<u64>,
) -> sqlx::Result<Option<String>> {
    let Some(max) = max_bytes else {
        return Ok(None);
    };
    let used = used_bytes(pool).await?;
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
pub async fn delete_finished_before(pool: &SqlitePool, age: Duration) -> sqlx::Result<u64> {
    let done = sqlx::query(
        "DELETE FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled')
           AND finished_at IS NOT NULL
           AND finished_at < strftime('%Y-%m-%dT%H:%M:%fZ', 'now', ?1)",
    )
    .bind(format!("-{:.3} seconds", age.as_secs_f64()))
    .execute(pool)
    .await;
    Ok(super::jobs::wrote(done)?.rows_affected())
}
