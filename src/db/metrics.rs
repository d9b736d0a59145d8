//! What `GET /metrics` reads from the database: the jobs by state and kind, and histograms of
//! their run time and queue wait over the jobs the database holds (finished jobs leave it with
//! `--keep-days`), so that every node of one service reports the same numbers.

use super::{Db, with_pool};
use sqlx::Row;

/// Upper bounds (seconds) of the job histograms' buckets; `+Inf` is the count.
pub const JOB_BUCKETS: &[f64] = &[
    0.1, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 300.0, 900.0, 3600.0,
];

/// Jobs in one state of one kind.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JobCount {
    pub status: String,
    pub kind: String,
    pub jobs: i64,
}

pub async fn job_counts(db: &Db) -> sqlx::Result<Vec<JobCount>> {
    let rows: Vec<(String, String, i64)> = with_pool!(db, p => sqlx::query_as(
        "SELECT status, kind, COUNT(*) FROM jobs GROUP BY status, kind ORDER BY status, kind",
    )
    .fetch_all(p)
    .await)?;
    Ok(rows
        .into_iter()
        .map(|(status, kind, jobs)| JobCount { status, kind, jobs })
        .collect())
}

/// Which span of a job's life a histogram measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Span {
    /// From its (last) start to its end, for the jobs that ran and finished.
    Run,
    /// From its creation to its (last) start, for the jobs that started.
    Wait,
}

/// One kind's histogram: cumulative counts per [`JOB_BUCKETS`] bound, the count and the sum.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    pub kind: String,
    pub buckets: Vec<i64>,
    pub count: i64,
    pub sum: f64,
}

pub async fn job_seconds(db: &Db, span: Span) -> sqlx::Result<Vec<Histogram>> {
    let (from, to) = match span {
        Span::Run => ("started_at", "finished_at"),
        Span::Wait => ("created_at", "started_at"),
    };
    let secs = db.dialect().seconds_between(from, to);
    let buckets: String = JOB_BUCKETS
        .iter()
        .map(|b| format!(", SUM(CASE WHEN d <= {b:?} THEN 1 ELSE 0 END)"))
        .collect();
    let sql = format!(
        "SELECT kind, COUNT(*), COALESCE(SUM(d), 0.0){buckets}
         FROM (SELECT kind, {secs} AS d FROM jobs
               WHERE {from} IS NOT NULL AND {to} IS NOT NULL) AS spans
         GROUP BY kind ORDER BY kind"
    );
    with_pool!(db, p => {
        let rows = sqlx::query(sqlx::AssertSqlSafe(sql)).fetch_all(p).await?;
        rows.iter()
            .map(|r| {
                Ok(Histogram {
                    kind: r.try_get(0)?,
                    count: r.try_get(1)?,
                    sum: r.try_get(2)?,
                    buckets: (0..JOB_BUCKETS.len())
                        .map(|i| r.try_get::<i64, _>(3 + i))
                        .collect::<sqlx::Result<_>>()?,
                })
            })
            .collect()
    })
}
