//! The job queue's SQL. A claim is one `UPDATE ... RETURNING`; every write after it is fenced on
//! `(id, claims)` and `status = 'running'`, so a worker that lost its lease changes nothing.
//!
//! Counting (migration 0003): `claims` is bumped by every claim and is the fence; `attempt`
//! counts the runs that did not end in a graceful hand-back (a shutdown gives its attempt back);
//! `crashes` counts the expired leases charged to the job, and it fails once they reach
//! `--max-attempts`. A lease that expires is charged only if the job was the only one its
//! process was running; a job that died beside others is not charged but marked `solo`, and a
//! solo job runs alone in its process (see `claim`). So when a process dies with K jobs, none of
//! them pays; each is retried alone, the innocent ones finish, and the one that kills its process
//! dies alone and is charged each time, until it fails.

use super::dialect::begin_checked_write;
use super::{Db, first, with_pool};

mod lease;
pub use lease::{
    Outcome, Recovered, cancel_requested, claim, extend_lease, finish, heartbeat, recover,
    running_in_process, set_progress,
};
mod changes;
pub use changes::{Version, next_write, version, writes};
pub(crate) use changes::{wrote, wrote_job};

/// Declares a word of a job row that is stored in a TEXT column and sent in JSON, each word
/// spelled once: sqlx, serde (and so the OpenAPI schema) and `as_str`/`Display` take it from here.
macro_rules! job_word {
    ($(#[$doc:meta])* pub enum $name:ident { $($variant:ident = $word:tt,)+ }) => {
        $(#[$doc])*
        #[derive(
            Debug,
            Clone,
            Copy,
            PartialEq,
            Eq,
            sqlx::Type,
            serde::Serialize,
            serde::Deserialize,
            utoipa::ToSchema,
        )]
        #[sqlx(type_name = "TEXT")]
        pub enum $name {
            $(#[sqlx(rename = $word)] #[serde(rename = $word)] $variant,)+
        }

        impl $name {
            pub fn as_str(self) -> &'static str {
                match self {
                    $($name::$variant => $word,)+
                }
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }
    };
}

job_word! {
    /// Where a job is in its life: queued -> running -> succeeded | failed | cancelled (a queued
    /// job may also be cancelled; a running one may go back to queued when its lease expires or
    /// its process stops).
    pub enum JobStatus {
        Queued = "queued",
        Running = "running",
        Succeeded = "succeeded",
        Failed = "failed",
        Cancelled = "cancelled",
    }
}

job_word! {
    /// What a job does: calibrate a robot from a dataset, or plan the poses to measure (a plan too
    /// large to answer at once; it has no dataset).
    pub enum JobKind {
        Calibrate = "calibrate",
        Plan = "plan",
    }
}

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct JobRow {
    /// The internal row id.
    pub id: i64,
    /// The public id (a UUIDv7, see migration 0006).
    pub uid: String,
    pub kind: JobKind,
    /// The datasets' public ids (kept after they are deleted); none for a plan.
    pub dataset_uid: Option<String>,
    pub validation_dataset_uid: Option<String>,
    pub status: JobStatus,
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
    /// Who submitted it (NULL: accounts were off).
    pub owner: Option<String>,
}

const COLUMNS: &str = "id, uid, kind, dataset_uid, validation_dataset_uid, status, request, seed, attempt, \
     progress, cancel_requested, error, result, created_at, started_at, finished_at, owner";

/// What a worker needs to run a claimed job.
#[derive(Debug, Clone, sqlx::FromRow)]
pub struct Claimed {
    pub id: i64,
    /// The public id, for the logs.
    pub uid: String,
    /// This claim's fencing token (the `claims` counter): every later write passes it.
    pub claim: i64,
    pub attempt: i64,
    /// The job must run alone in its process (it died beside other jobs before).
    pub solo: bool,
    pub kind: JobKind,
    /// None for a plan.
    pub dataset_id: Option<i64>,
    pub validation_dataset_id: Option<i64>,
    pub request: String,
    pub robot: String,
    pub cancel_requested: bool,
}

pub struct NewJob<'a> {
    pub kind: JobKind,
    /// The dataset's row id; None for a plan.
    pub dataset_id: Option<i64>,
    pub validation_dataset_id: Option<i64>,
    pub request: &'a str,
    pub robot: &'a str,
    pub seed: i64,
    /// Who submits it (None: accounts are off).
    pub owner: Option<&'a str>,
}

pub enum Submitted {
    /// Its row id and public id.
    Queued(i64, String),
    QueueFull,
    /// The submitter already has `per_user` jobs waiting.
    UserQuotaFull,
    DatasetGone,
}

/// How many jobs may wait: in all, and of one owner (jobs without an owner, made while
/// accounts are off, count only towards the total).
#[derive(Clone, Copy, Debug)]
pub struct QueueQuota {
    pub total: i64,
    pub per_user: i64,
}

const INSERT: &str = "INSERT INTO jobs (uid, kind, dataset_id, dataset_uid, validation_dataset_id,
                       validation_dataset_uid, request, robot, seed, owner)
     SELECT $8, $9, $1, (SELECT uid FROM datasets WHERE id = $1), $2,
            (SELECT uid FROM datasets WHERE id = $2), $3, $4, $5, $7
     WHERE ($1 IS NULL OR EXISTS (SELECT 1 FROM datasets WHERE id = $1))
       AND ($2 IS NULL OR EXISTS (SELECT 1 FROM datasets WHERE id = $2))
       AND (SELECT COUNT(*) FROM jobs WHERE status = 'queued') < $6
       AND ($7 IS NULL OR (SELECT COUNT(*) FROM jobs
                           WHERE status = 'queued' AND lower(owner) = lower($7)) < $10)
     RETURNING id";

/// Queues a job if its datasets still exist, fewer than `quota.total` jobs wait, and fewer
/// than `quota.per_user` of its owner's.
pub async fn insert(db: &Db, j: NewJob<'_>, quota: QueueQuota) -> sqlx::Result<Submitted> {
    let uid = super::new_uid();
    // The row and its checks in one transaction. On SQLite it commits without an fsync of its
    // own, and the group fsync below makes it durable before the caller answers (`durable`).
    macro_rules! insert_in {
        ($tx:expr) => {{
            let mut tx = $tx;
            let id = sqlx::query_scalar(INSERT)
                .bind(j.dataset_id)
                .bind(j.validation_dataset_id)
                .bind(j.request)
                .bind(j.robot)
                .bind(j.seed)
                .bind(quota.total)
                .bind(j.owner)
                .bind(&uid)
                .bind(j.kind)
                .bind(quota.per_user)
                .fetch_all(&mut *tx)
                .await
                .map(first)?;
            tx.commit().await?;
            Ok::<Option<i64>, sqlx::Error>(id)
        }};
    }
    let mut pending = None;
    let id = match db {
        Db::Sqlite(p) => {
            let mut lax = super::Lax::acquire(p).await?;
            let begin = db.dialect().begin_write();
            let commit = super::durable::begin(db);
            let id = async { insert_in!(sqlx::Connection::begin_with(lax.conn(), begin).await?) };
            let id = id.await;
            pending = Some(commit.returned());
            lax.restore().await;
            id
        }
        Db::Postgres(p) => insert_in!(begin_checked_write(db.dialect(), p).await?),
    };
    // A new row: nothing could hold a view of it; an error wrote nothing (one transaction).
    if let Some(id) = id? {
        if let Some(p) = pending {
            p.durable().await.map_err(sqlx::Error::Io)?;
        }
        wrote_job(id, ());
        return Ok(Submitted::Queued(id, uid));
    }
    let (full, mine): (bool, bool) = with_pool!(db, p => sqlx::query_as(
        "SELECT (SELECT COUNT(*) FROM jobs WHERE status = 'queued') >= $1,
                ($3 IS NOT NULL AND (SELECT COUNT(*) FROM jobs
                                     WHERE status = 'queued' AND lower(owner) = lower($3)) >= $2)",
    )
    .bind(quota.total)
    .bind(quota.per_user)
    .bind(j.owner)
    .fetch_one(p)
    .await)?;
    Ok(if full {
        Submitted::QueueFull
    } else if mine {
        Submitted::UserQuotaFull
    } else {
        Submitted::DatasetGone
    })
}

/// The row id of the job with public id `uid`.
pub async fn id_of(db: &Db, uid: &str) -> sqlx::Result<Option<i64>> {
    with_pool!(db, p => sqlx::query_scalar("SELECT id FROM jobs WHERE uid = $1")
        .bind(uid)
        .fetch_optional(p)
        .await)
}

/// The job with public id `uid`.
pub async fn get_by_uid(db: &Db, uid: &str) -> sqlx::Result<Option<JobRow>> {
    let sql = format!("SELECT {COLUMNS} FROM jobs WHERE uid = $1");
    let row = with_pool!(db, p => sqlx::query_as(sqlx::AssertSqlSafe(sql))
        .bind(uid)
        .fetch_optional(p)
        .await)?;
    shown(db, row.as_slice()).await?;
    Ok(row)
}

pub async fn get(db: &Db, id: i64) -> sqlx::Result<Option<JobRow>> {
    let sql = format!("SELECT {COLUMNS} FROM jobs WHERE id = $1");
    let row = with_pool!(db, p => sqlx::query_as(sqlx::AssertSqlSafe(sql))
        .bind(id)
        .fetch_optional(p)
        .await)?;
    shown(db, row.as_slice()).await?;
    Ok(row)
}

/// Rows read to be shown: an ended job may have ended in a commit not yet on disk (`finish`),
/// so it is shown only once that commit is (at once, when nothing waits for an fsync).
async fn shown(db: &Db, rows: &[JobRow]) -> sqlx::Result<()> {
    if rows.iter().any(|r| r.status.has_ended()) {
        super::durable::barrier(db).await.map_err(sqlx::Error::Io)?;
    }
    Ok(())
}

impl JobStatus {
    /// Succeeded, failed or cancelled: nothing more will happen to the job.
    pub fn has_ended(self) -> bool {
        matches!(
            self,
            JobStatus::Succeeded | JobStatus::Failed | JobStatus::Cancelled
        )
    }
}

/// Newest first, optionally only one status; results are left out of the listing.
pub async fn list(db: &Db, status: Option<&str>, limit: i64) -> sqlx::Result<Vec<JobRow>> {
    let rows = with_pool!(db, p => sqlx::query_as(
        "SELECT id, uid, kind, dataset_uid, validation_dataset_uid, status, request, seed,
                attempt, progress, cancel_requested, error, NULL AS result, created_at,
                started_at, finished_at, owner
         FROM jobs WHERE ($1 IS NULL OR status = $1) ORDER BY uid DESC LIMIT $2",
    )
    .bind(status)
    .bind(limit)
    .fetch_all(p)
    .await)?;
    shown(db, &rows).await?;
    Ok(rows)
}

pub enum Cancel {
    /// It was queued and is now cancelled.
    Cancelled,
    /// It is running; the worker has been asked to stop.
    Requested,
    Finished,
    NotFound,
}

pub async fn request_cancel(db: &Db, id: i64) -> sqlx::Result<Cancel> {
    let sql = db.sql(
        "UPDATE jobs SET cancel_requested = TRUE,
             status = CASE WHEN status = 'queued' THEN 'cancelled' ELSE status END,
             finished_at = CASE WHEN status = 'queued' THEN {NOW} ELSE finished_at END
         WHERE id = $1 AND status IN ('queued', 'running') RETURNING status",
    );
    let status: sqlx::Result<Option<String>> = with_pool!(db, p => sqlx::query_scalar(sql)
        .bind(id)
        .fetch_all(p)
        .await
        .map(first));
    let status = wrote_job(id, status)?;
    Ok(match status.as_deref() {
        Some("running") => Cancel::Requested,
        Some(_) => Cancel::Cancelled,
        None if get(db, id).await?.is_some() => Cancel::Finished,
        None => Cancel::NotFound,
    })
}

pub enum Deleted {
    Yes,
    NotFound,
    Active,
}

/// Deletes a finished job; a queued or running one must be cancelled first.
pub async fn delete(db: &Db, id: i64) -> sqlx::Result<Deleted> {
    let done = with_pool!(db, p => sqlx::query(
        "DELETE FROM jobs WHERE id = $1 AND status NOT IN ('queued', 'running')",
    )
    .bind(id)
    .execute(p)
    .await
    .map(|d| d.rows_affected()));
    if wrote_job(id, done)? > 0 {
        return Ok(Deleted::Yes);
    }
    Ok(match get(db, id).await? {
        Some(_) => Deleted::Active,
        None => Deleted::NotFound,
    })
}

/// One page of jobs, newest first: at most `limit` with a public id below `before` (all when
/// none; ids sort by age), only of one status and one owner (any case) when given.
pub async fn list_page(
    db: &Db,
    status: Option<JobStatus>,
    owner: Option<&str>,
    before: Option<&str>,
    limit: i64,
) -> sqlx::Result<Vec<JobRow>> {
    let rows = with_pool!(db, p => sqlx::query_as(
        "SELECT id, uid, kind, dataset_uid, validation_dataset_uid, status, request, seed,
                attempt, progress, cancel_requested, error, NULL AS result, created_at,
                started_at, finished_at, owner
         FROM jobs WHERE ($1 IS NULL OR status = $1) AND ($2 IS NULL OR uid < $2)
           AND ($4 IS NULL OR lower(owner) = lower($4))
         ORDER BY uid DESC LIMIT $3",
    )
    .bind(status)
    .bind(before)
    .bind(limit)
    .bind(owner)
    .fetch_all(p)
    .await)?;
    shown(db, &rows).await?;
    Ok(rows)
}

/// How often a job was claimed, tried and charged with a crash (see the module comment).
#[derive(Debug, Clone, Copy, PartialEq, Eq, sqlx::FromRow)]
pub struct Tries {
    pub claims: i64,
    pub attempt: i64,
    pub crashes: i64,
    /// It must run alone in its process.
    pub solo: bool,
}

pub async fn tries(db: &Db, id: i64) -> sqlx::Result<Option<Tries>> {
    with_pool!(db, p => sqlx::query_as(
        "SELECT claims, attempt, crashes, solo FROM jobs WHERE id = $1",
    )
    .bind(id)
    .fetch_optional(p)
    .await)
}

/// The queue's totals: its jobs, their claims and attempts, and the results stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, sqlx::FromRow)]
pub struct Tally {
    pub jobs: i64,
    pub claims: i64,
    pub attempts: i64,
    pub results: i64,
}

pub async fn tally(db: &Db) -> sqlx::Result<Tally> {
    with_pool!(db, p => sqlx::query_as(
        "SELECT COUNT(*) AS jobs, CAST(COALESCE(SUM(claims), 0) AS BIGINT) AS claims,
                CAST(COALESCE(SUM(attempt), 0) AS BIGINT) AS attempts, COUNT(result) AS results
         FROM jobs",
    )
    .fetch_one(p)
    .await)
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

    const QUOTA: QueueQuota = QueueQuota {
        total: 10,
        per_user: 10,
    };

    #[tokio::test]
    async fn every_job_write_moves_the_write_counter() {
        let dir = tempfile::tempdir().unwrap();
        let pool = db::connect(&db::Location::File(dir.path().join("t.db")))
            .await
            .unwrap();
        let csv = b"q1,q2,q3,q4,q5,q6,r\n";
        let ds = datasets::NewDataset {
            name: "d",
            kind: "1d",
            points: 0,
            joints: 6,
            csv,
            owner: None,
        };
        let ds = datasets::insert(&pool, ds).await.unwrap().id;
        let new = |seed| NewJob {
            kind: JobKind::Calibrate,
            dataset_id: Some(ds),
            validation_dataset_id: None,
            request: "{}",
            robot: "{}",
            seed,
            owner: None,
        };
        let Submitted::Queued(a, _) = moves(insert(&pool, new(1), QUOTA)).await else {
            panic!("not queued")
        };
        let Submitted::Queued(b, _) = moves(insert(&pool, new(2), QUOTA)).await else {
            panic!("not queued")
        };
        let lease = db::now_ms() + 60_000;
        let claimed = moves(claim(&pool, "me", lease, true)).await.unwrap();
        assert_eq!(claimed.id, a);
        moves(set_progress(&pool, a, claimed.claim, 0.5)).await;
        moves(heartbeat(&pool, a, claimed.claim, lease, 0.6)).await;
        moves(extend_lease(&pool, a, claimed.claim, 0)).await;
        moves(request_cancel(&pool, b)).await;
        moves(recover(&pool, db::now_ms(), 3, &[])).await;
        let claimed = moves(claim(&pool, "me", lease, true)).await.unwrap();
        moves(finish(&pool, a, claimed.claim, Outcome::Failed("x"))).await;
        moves(delete(&pool, a)).await;
    }
}
