//! The worker's side of the queue: a claim, its heartbeats and progress, the final write, and the
//! sweep of expired leases. Every write after the claim is fenced on `(id, claims)` and
//! `status = 'running'` (see the parent module's comment on counting).

use super::super::{Db, first, with_lax, with_pool};
use super::{Claimed, wrote, wrote_job};

/// Claims the oldest queued job for `owner` until `lease_until` (ms), in one statement. `alone`
/// says the caller runs no other job: a `solo` job at the head of the queue is claimed only
/// then (it waits, first in line, until its process is idle), and the caller must claim nothing
/// beside it.
pub async fn claim(
    db: &Db,
    owner: &str,
    lease_until: i64,
    alone: bool,
) -> sqlx::Result<Option<Claimed>> {
    let head = db.dialect().claim_head();
    let sql = db.sql(&format!(
        "UPDATE jobs SET status = 'running', attempt = attempt + 1, claims = claims + 1,
             lease_owner = $1, lease_expires_at = $2, progress = 0, started_at = {{NOW}}
         WHERE id = ({head}) AND status = 'queued' AND (NOT solo OR $3)
         RETURNING id, uid, claims AS claim, attempt, solo, kind, dataset_id, validation_dataset_id,
                   request, robot, cancel_requested"
    ));
    // Not synced: a claim lost to a power cut leaves the job queued, to be claimed again.
    let claimed: sqlx::Result<Option<Claimed>> = with_lax!(db, p => sqlx::query_as(sql)
        .bind(owner)
        .bind(lease_until)
        .bind(alone)
        .fetch_all(p)
        .await
        .map(first));
    match claimed {
        Ok(Some(c)) => Ok(Some(wrote_job(c.id, c))),
        // No row matched: nothing changed.
        Ok(None) => Ok(None),
        Err(e) => wrote(Err(e)),
    }
}

/// Extends the lease; `None` if this claim no longer holds the job, else its cancel flag.
pub async fn heartbeat(
    db: &Db,
    id: i64,
    claim: i64,
    lease_until: i64,
    progress: f64,
) -> sqlx::Result<Option<bool>> {
    let beat = with_lax!(db, p => sqlx::query_scalar(
        "UPDATE jobs SET lease_expires_at = $3, progress = $4
         WHERE id = $1 AND claims = $2 AND status = 'running' RETURNING cancel_requested",
    )
    .bind(id)
    .bind(claim)
    .bind(lease_until)
    .bind(progress)
    .fetch_all(p)
    .await
    .map(first));
    wrote_job(id, beat)
}

/// A running job's cancel flag, read without writing; `None` if this claim no longer holds it.
pub async fn cancel_requested(db: &Db, id: i64, claim: i64) -> sqlx::Result<Option<bool>> {
    with_pool!(db, p => sqlx::query_scalar(
        "SELECT cancel_requested FROM jobs WHERE id = $1 AND claims = $2 AND status = 'running'",
    )
    .bind(id)
    .bind(claim)
    .fetch_optional(p)
    .await)
}

pub async fn set_progress(db: &Db, id: i64, claim: i64, progress: f64) -> sqlx::Result<bool> {
    let done = with_lax!(db, p => sqlx::query(
        "UPDATE jobs SET progress = $3 WHERE id = $1 AND claims = $2 AND status = 'running'",
    )
    .bind(id)
    .bind(claim)
    .bind(progress)
    .execute(p)
    .await
    .map(|d| d.rows_affected()));
    Ok(wrote_job(id, done)? == 1)
}

/// How a run ended, as the worker saw it.
#[derive(Debug, Clone, Copy)]
pub enum Outcome<'a> {
    Succeeded(&'a str),
    Failed(&'a str),
    /// Stopped: cancelled if a user asked, otherwise (shutdown) handed back to the queue.
    Stopped,
}

const FINISH_SUCCEEDED: &str = "UPDATE jobs SET status = 'succeeded', result = $3, progress = 1,
         error = NULL, lease_owner = NULL, lease_expires_at = NULL, finished_at = {NOW}
     WHERE id = $1 AND claims = $2 AND status = 'running'";
const FINISH_FAILED: &str = "UPDATE jobs SET status = 'failed', error = $3,
         lease_owner = NULL, lease_expires_at = NULL, finished_at = {NOW}
     WHERE id = $1 AND claims = $2 AND status = 'running'";
// $3 is NULL here; every variant binds the same three values. A hand-back gives the attempt
// back: a graceful stop is not a try.
const FINISH_STOPPED: &str = "UPDATE jobs SET
         status = CASE WHEN cancel_requested THEN 'cancelled' ELSE 'queued' END,
         attempt = CASE WHEN cancel_requested OR attempt = 0 THEN attempt ELSE attempt - 1 END,
         finished_at = CASE WHEN cancel_requested THEN {NOW} ELSE NULL END,
         error = COALESCE($3, error), lease_owner = NULL, lease_expires_at = NULL
     WHERE id = $1 AND claims = $2 AND status = 'running'";

/// Records the end of a run; `false` if the claim had lost the job (nothing written). It
/// returns once the end is on disk: on SQLite it commits without an fsync of its own and waits
/// for the group fsync (`db::durable`), and every read that shows an ended job waits for the
/// same (`durable::barrier`), so no one sees an end that a power cut could take back. (If that
/// fsync fails the end stays committed, to be synced by the next; the retry then finds the job
/// ended and reports the claim lost.)
pub async fn finish(db: &Db, id: i64, claim: i64, outcome: Outcome<'_>) -> sqlx::Result<bool> {
    let (sql, text) = match outcome {
        Outcome::Succeeded(result) => (FINISH_SUCCEEDED, Some(result)),
        Outcome::Failed(error) => (FINISH_FAILED, Some(error)),
        Outcome::Stopped => (FINISH_STOPPED, None),
    };
    let sql = db.sql(sql);
    let commit = super::super::durable::begin(db);
    let done = with_lax!(db, p => sqlx::query(sql)
        .bind(id)
        .bind(claim)
        .bind(text)
        .execute(p)
        .await
        .map(|d| d.rows_affected()));
    let pending = commit.returned();
    if done.is_ok() {
        pending.durable().await.map_err(sqlx::Error::Io)?;
    }
    Ok(wrote_job(id, done)? == 1)
}

/// Extends the lease of a run that still holds the job (used while its final write is retried).
pub async fn extend_lease(db: &Db, id: i64, claim: i64, lease_until: i64) -> sqlx::Result<bool> {
    let done = with_lax!(db, p => sqlx::query(
        "UPDATE jobs SET lease_expires_at = $3 WHERE id = $1 AND claims = $2 AND status = 'running'",
    )
    .bind(id)
    .bind(claim)
    .bind(lease_until)
    .execute(p)
    .await
    .map(|d| d.rows_affected()));
    Ok(wrote_job(id, done)? == 1)
}

#[derive(sqlx::FromRow)]
struct Expired {
    id: i64,
    claims: i64,
    /// Other jobs of the same process were running too.
    shared: bool,
}

/// What a sweep of expired leases did.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Recovered {
    /// Back in the queue (or cancelled, if a user had asked).
    pub requeued: u64,
    /// Failed: their crashes reached `max_attempts`.
    pub failed: u64,
}

/// Recovers running jobs whose lease ended before `now_ms`, except the ids in `held` (this
/// process's own live runs, e.g. one retrying its final write on a full disk). A live lease of
/// another process is never touched, at startup too.
///
/// Charging: a job is charged a crash only if no other job of the same lease owner was running;
/// otherwise it is marked `solo` and runs alone next time (see the module comment). A job whose
/// crashes reach `max_attempts` is failed; one a user asked to cancel is cancelled.
pub async fn recover(
    db: &Db,
    now_ms: i64,
    max_attempts: i64,
    held: &[i64],
) -> sqlx::Result<Recovered> {
    let expired: Vec<Expired> = with_pool!(db, p => sqlx::query_as(
        "SELECT id, claims, (SELECT COUNT(*) FROM jobs o WHERE o.status = 'running'
                             AND o.lease_owner IS NOT DISTINCT FROM j.lease_owner) > 1 AS shared
         FROM jobs j WHERE status = 'running' AND lease_expires_at < $1",
    )
    .bind(now_ms)
    .fetch_all(p)
    .await)?;
    let sql = db.sql(
        "UPDATE jobs SET
             crashes = crashes + $3,
             solo = (solo OR $4),
             status = CASE WHEN cancel_requested THEN 'cancelled'
                           WHEN crashes + $3 >= $5 THEN 'failed' ELSE 'queued' END,
             error = CASE WHEN NOT cancel_requested AND crashes + $3 >= $5
                          THEN 'the process running this job died (or lost its lease) ' ||
                               (crashes + $3) || ' times while it ran alone; giving up ' ||
                               '(--max-attempts ' || $5 || ')' ELSE error END,
             finished_at = CASE WHEN cancel_requested OR crashes + $3 >= $5
                                THEN {NOW} ELSE NULL END,
             lease_owner = NULL, lease_expires_at = NULL
         WHERE id = $1 AND claims = $2 AND status = 'running' RETURNING status",
    );
    let mut out = Recovered::default();
    for e in expired.into_iter().filter(|e| !held.contains(&e.id)) {
        // Each row on its own, fenced on its claim: a sweep racing another process's sweep (or
        // the job's own late write) changes a row at most once.
        let charge = i64::from(!e.shared);
        let sql = sqlx::AssertSqlSafe(sql.0.clone());
        let status: sqlx::Result<Option<String>> = with_pool!(db, p => sqlx::query_scalar(sql)
            .bind(e.id)
            .bind(e.claims)
            .bind(charge)
            .bind(e.shared)
            .bind(max_attempts)
            .fetch_all(p)
            .await
            .map(first));
        match wrote_job(e.id, status)?.as_deref() {
            Some("failed") => out.failed += 1,
            Some(_) => out.requeued += 1,
            None => {}
        }
    }
    Ok(out)
}

/// The public ids of the jobs process `pid` runs now: its worker's lease owner is
/// `PID-random` (`worker::Worker::start`).
pub async fn running_in_process(db: &Db, pid: u32) -> sqlx::Result<Vec<String>> {
    with_pool!(db, p => sqlx::query_scalar(
        "SELECT uid FROM jobs WHERE status = 'running' AND lease_owner LIKE $1 || '-%'",
    )
    .bind(pid.to_string())
    .fetch_all(p)
    .await)
}
