//! Storage quotas and retention: how much the database holds, and the sweep of old jobs.

use super::{Db, with_pool};
use std::time::Duration;

/// Bytes the database holds (how each dialect counts them: [`Dialect::used_bytes`](super::dialect::Dialect::used_bytes)).
pub async fn used_bytes(db: &Db) -> sqlx::Result<u64> {
    let sql = db.dialect().used_bytes();
    let bytes: i64 = with_pool!(db, p => sqlx::query_scalar(sql).fetch_one(p).await)?;
    Ok(bytes.max(0) as u64)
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
    let sql = format!(
        "DELETE FROM jobs WHERE status IN ('succeeded', 'failed', 'cancelled')
           AND finished_at IS NOT NULL AND finished_at < {}",
        db.dialect().seconds_ago()
    );
    let done = with_pool!(db, p => sqlx::query(sqlx::AssertSqlSafe(sql))
        .bind(age.as_secs_f64())
        .execute(p)
        .await
        .map(|d| d.rows_affected()));
    super::jobs::wrote(done)
}
