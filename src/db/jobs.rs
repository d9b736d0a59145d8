//! The job queue's SQL. A claim is one `UPDATE ... RETURNING`; every write after it is fenced on
//! `(id, attempt)` and `status = 'running'`, so a worker that lost its lease changes nothing.

use sqlx::SqlitePool;
use std::sync::atomic::{AtomicU64, Ordering};

/// Counts the writes to `jobs` this process has made. Each write bumps it once it has returned,
/// committed or not, so a view read before a write is known to be stale after it (the job view
/// cache, `http::job_views`, keys its entries on this).
static WRITES: AtomicU64 = AtomicU64::new(0);

/// The number of job writes this process has finished so far.
pub fn writes() -> u64 {
    WRITES.load(Ordering::Acquire)
}

fn wrote<T>(outcome: T) -> T {
    WRITES.fetch_add(1, Ordering::AcqRel);
    outcome
}

const NOW: &str = "strftime('%Y-%m-%dT%H:%M:%fZ', 'now')";

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct JobRow {
    pub id: i64,
    pub dataset_id: i64,
    pub validation_dataset_id: Option<i64>,
    pub status: String,
    pub request: String,
    pub seed: i64,
    pub attempt: i64,
    pub progress: f64,
    pub cancel_requested: bool,
    pub error: Option<String>,
    pub result: Option<String>,
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
}

const COLUMNS: &str = "id, dataset_id, validation_dataset_id, status, request, seed, attempt, \
     progress, cancel_requested, error, result, created_at, started_at, finished_at";

/// What a worker needs to run a claimed job.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct Claimed {
    pub id: i64,
    pub attempt: i64,
    pub dataset_id: i64,
    pub validation_dataset_id: Option<i64>,
    pub request: String,
    pub robot: String,
    pub cancel_requested: bool,
}

pub struct NewJob<'a> {
    pub dataset_id: i64,
    pub validation_dataset_id: Option<i64>,
    pub request: &'a str,
    pub robot: &'a str,
    pub seed: i64,
}

pub enum Submitted {
    Queued(i64),
    QueueFull,
    DatasetGone,
}

/// Queues a job if its datasets still exist and fewer than `max_queued` jobs wait.
pub async fn insert(pool: &SqlitePool, j: NewJob<'_>, max_queued: i64) -> sqlx::Result<Submitted> {
    let id: sqlx::Result<Option<i64>> = sqlx::query_scalar(
        "INSERT INTO jobs (dataset_id, validation_dataset_id, request, robot, seed)
         SELECT ?1, ?2, ?3, ?4, ?5
         WHERE EXISTS (SELECT 1 FROM datasets WHERE id = ?1)
           AND (?2 IS NULL OR EXISTS (SELECT 1 FROM datasets WHERE id = ?2))
           AND (SELECT COUNT(*) FROM jobs WHERE status = 'queued') < ?6
         RETURNING id",
    )
    .bind(j.dataset_id)
    .bind(j.validation_dataset_id)
    .bind(j.request)
    .bind(j.robot)
    .bind(j.seed)
    .bind(max_queued)
    .fetch_optional(pool)
    .await;
    if let Some(id) = wrote(id)? {
        return Ok(Submitted::Queued(id));
    }
    let full: bool =
        sqlx::query_scalar("SELECT (SELECT COUNT(*) FROM jobs WHERE status = 'queued') >= ?")
            .bind(max_queued)
            .fetch_one(pool)
            .await?;
    Ok(if full {
        Submitted::QueueFull
    } else {
        Submitted::DatasetGone
    })
}

pub async fn get(pool: &SqlitePool, id: i64) -> sqlx::Result<Option<JobRow>> {
    sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {COLUMNS} FROM jobs WHERE id = ?"
    )))
    .bind(id)
    .fetch_optional(pool)
    .await
}

/// Newest first, optionally only one status; results are left out of the listing.
pub async fn list(
    pool: &SqlitePool,
    status: Option<&str>,
    limit: i64,
) -> sqlx::Result<Vec<JobRow>> {
    sqlx::query_as(
        "SELECT id, dataset_id, validation_dataset_id, status, request, seed, attempt, progress,
                cancel_requested, error, NULL AS result, created_at, started_at, finished_at
         FROM jobs WHERE (?1 IS NULL OR status = ?1) ORDER BY id DESC LIMIT ?2",
    )
    .bind(status)
    .bind(limit)
    .fetch_all(pool)
    .await
}

pub enum Cancel {
    /// It was queued and is now cancelled.
    Cancelled,
    /// It is running; the worker has been asked to stop.
    Requested,
    Finished,
    NotFound,
}

pub async fn request_cancel(pool: &SqlitePool, id: i64) -> sqlx::Result<Cancel> {
    let status: sqlx::Result<Option<String>> = sqlx::query_scalar(sqlx::AssertSqlSafe(format!(
        "UPDATE jobs SET cancel_requested = 1,
             status = CASE WHEN status = 'queued' THEN 'cancelled' ELSE status END,
             finished_at = CASE WHEN status = 'queued' THEN {NOW} ELSE finished_at END
         WHERE id = ? AND status IN ('queued', 'running') RETURNING status"
    )))
    .bind(id)
    .fetch_optional(pool)
    .await;
    let status = wrote(status)?;
    Ok(match status.as_deref() {
        Some("running") => Cancel::Requested,
        Some(_) => Cancel::Cancelled,
        None if get(pool, id).await?.is_some() => Cancel::Finished,
        None => Cancel::NotFound,
    })
}

pub enum Deleted {
    Yes,
    NotFound,
    Active,
}

/// Deletes a finished job; a queued or running one must be cancelled first.
pub async fn delete(pool: &SqlitePool, id: i64) -> sqlx::Result<Deleted> {
    let done = sqlx::query("DELETE FROM jobs WHERE id = ? AND status NOT IN ('queued', 'running')")
        .bind(id)
        .execute(pool)
        .await;
    let done = wrote(done)?;
    if done.rows_affected() > 0 {
        return Ok(Deleted::Yes);
    }
    Ok(match get(pool, id).await? {
        Some(_) => Deleted::Active,
        None => Deleted::NotFound,
    })
}

/// Claims the oldest queued job for `owner` until `lease_until` (ms).
pub async fn claim(
    pool: &SqlitePool,
    owner: &str,
    lease_until: i64,
) -> sqlx::Result<Option<Claimed>> {
    let claimed = sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "UPDATE jobs SET status = 'running', attempt = attempt + 1, lease_owner = ?1,
             lease_expires_at = ?2, progress = 0, started_at = {NOW}
         WHERE id = (SELECT id FROM jobs WHERE status = 'queued' ORDER BY id LIMIT 1)
           AND status = 'queued'
         RETURNING id, attempt, dataset_id, validation_dataset_id, request, robot, cancel_requested"
    )))
    .bind(owner)
    .bind(lease_until)
    .fetch_optional(pool)
    .await;
    wrote(claimed)
}

/// Extends the lease; `None` if this attempt no longer holds the job, else its cancel flag.
pub async fn heartbeat(
    pool: &SqlitePool,
    id: i64,
    attempt: i64,
    lease_until: i64,
    progress: f64,
) -> sqlx::Result<Option<bool>> {
    let beat = sqlx::query_scalar(
        "UPDATE jobs SET lease_expires_at = ?3, progress = ?4
         WHERE id = ?1 AND attempt = ?2 AND status = 'running' RETURNING cancel_requested",
    )
    .bind(id)
    .bind(attempt)
    .bind(lease_until)
    .bind(progress)
    .fetch_optional(pool)
    .await;
    wrote(beat)
}

pub async fn set_progress(
    pool: &SqlitePool,
    id: i64,
    attempt: i64,
    progress: f64,
) -> sqlx::Result<bool> {
    let done = sqlx::query(
        "UPDATE jobs SET progress = ?3 WHERE id = ?1 AND attempt = ?2 AND status = 'running'",
    )
    .bind(id)
    .bind(attempt)
    .bind(progress)
    .execute(pool)
    .await;
    Ok(wrote(done)?.rows_affected() == 1)
}

/// How a run ended, as the worker saw it.
pub enum Outcome<'a> {
    Succeeded(&'a str),
    Failed(&'a str),
    /// Stopped: cancelled if a user asked, otherwise (shutdown) handed back to the queue.
    Stopped,
}

const FINISH_SUCCEEDED: &str = "UPDATE jobs SET status = 'succeeded', result = ?3, progress = 1,
         error = NULL, lease_owner = NULL, lease_expires_at = NULL, finished_at = {NOW}
     WHERE id = ?1 AND attempt = ?2 AND status = 'running'";
const FINISH_FAILED: &str = "UPDATE jobs SET status = 'failed', error = ?3,
         lease_owner = NULL, lease_expires_at = NULL, finished_at = {NOW}
     WHERE id = ?1 AND attempt = ?2 AND status = 'running'";
// ?3 is NULL here; every variant binds the same three values.
const FINISH_STOPPED: &str = "UPDATE jobs SET
         status = CASE WHEN cancel_requested = 1 THEN 'cancelled' ELSE 'queued' END,
         finished_at = CASE WHEN cancel_requested = 1 THEN {NOW} ELSE NULL END,
         error = COALESCE(?3, error), lease_owner = NULL, lease_expires_at = NULL
     WHERE id = ?1 AND attempt = ?2 AND status = 'running'";

/// Records the end of an attempt; `false` if the attempt had lost the job (nothing written).
pub async fn finish(
    pool: &SqlitePool,
    id: i64,
    attempt: i64,
    outcome: Outcome<'_>,
) -> sqlx::Result<bool> {
    let (sql, text) = match outcome {
        Outcome::Succeeded(result) => (FINISH_SUCCEEDED, Some(result)),
        Outcome::Failed(error) => (FINISH_FAILED, Some(error)),
        Outcome::Stopped => (FINISH_STOPPED, None),
    };
    let done = sqlx::query(sqlx::AssertSqlSafe(sql.replace("{NOW}", NOW)))
        .bind(id)
        .bind(attempt)
        .bind(text)
        .execute(pool)
        .await;
    Ok(wrote(done)?.rows_affected() == 1)
}

/// Hands running jobs whose lease ended before `now_ms` (all of them with `None`, at startup)
/// back to the queue, or fails them once they used `max_attempts`; returns how many.
pub async fn recover(
    pool: &SqlitePool,
    now_ms: Option<i64>,
    max_attempts: i64,
) -> sqlx::Result<u64> {
    let done = sqlx::query(sqlx::AssertSqlSafe(format!(
        "UPDATE jobs SET
             status = CASE WHEN cancel_requested = 1 THEN 'cancelled'
                           WHEN attempt >= ?2 THEN 'failed' ELSE 'queued' END,
             error = CASE WHEN cancel_requested = 0 AND attempt >= ?2
                          THEN 'the worker running this job stopped ' || attempt ||
                               ' times (crash or lost lease); giving up' ELSE error END,
             finished_at = CASE WHEN cancel_requested = 1 OR attempt >= ?2 THEN {NOW} ELSE NULL END,
             lease_owner = NULL, lease_expires_at = NULL
         WHERE status = 'running' AND (?1 IS NULL OR lease_expires_at < ?1)"
    )))
    .bind(now_ms)
    .bind(max_attempts)
    .execute(pool)
    .await;
    Ok(wrote(done)?.rows_affected())
}

/// One page of jobs, newest first: at most `limit` with an id below `before` (all when none).
pub async fn list_page(
    pool: &SqlitePool,
    status: Option<&str>,
    before: Option<i64>,
    limit: i64,
) -> sqlx::Result<Vec<JobRow>> {
    sqlx::query_as(
        "SELECT id, dataset_id, validation_dataset_id, status, request, seed, attempt, progress,
                cancel_requested, error, NULL AS result, created_at, started_at, finished_at
         FROM jobs WHERE (?1 IS NULL OR status = ?1) AND (?2 IS NULL OR id < ?2)
         ORDER BY id DESC LIMIT ?3",
    )
    .bind(status)
    .bind(before)
    .bind(limit)
    .fetch_all(pool)
    .await
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::db::{self, datasets};

    /// Runs `write` and says whether it moved the write counter (no other test here writes jobs).
    async fn moves<T>(write: impl std::future::Future<Output = sqlx::Result<T>>) -> T {
        let before = writes();
        let out = write.await.expect("the write succeeds");
        assert!(writes() > before, "a job write left the counter alone");
        out
    }

    #[tokio::test]
    async fn every_job_write_moves_the_write_counter() {
        let dir = tempfile::tempdir().unwrap();
        let pool = db::connect(&dir.path().join("t.db")).await.unwrap();
        let csv = b"q1,q2,q3,q4,q5,q6,r\n";
        let ds = datasets::NewDataset {
            name: "d",
            kind: "1d",
            points: 0,
            joints: 6,
            csv,
        };
        let ds = datasets::insert(&pool, ds).await.unwrap().id;
        let new = |seed| NewJob {
            dataset_id: ds,
            validation_dataset_id: None,
            request: "{}",
            robot: "{}",
            seed,
        };
        let Submitted::Queued(a) = moves(insert(&pool, new(1), 10)).await else {
            panic!("not queued")
        };
        let Submitted::Queued(b) = moves(insert(&pool, new(2), 10)).await else {
            panic!("not queued")
        };
        let lease = db::now_ms() + 60_000;
        let claimed = moves(claim(&pool, "me", lease)).await.unwrap();
        assert_eq!(claimed.id, a);
        moves(set_progress(&pool, a, claimed.attempt, 0.5)).await;
        moves(heartbeat(&pool, a, claimed.attempt, lease, 0.6)).await;
        moves(request_cancel(&pool, b)).await;
        moves(recover(&pool, None, 3)).await;
        let claimed = moves(claim(&pool, "me", lease)).await.unwrap();
        moves(finish(&pool, a, claimed.attempt, Outcome::Failed("x"))).await;
        moves(delete(&pool, a)).await;
    }
}
