//! Reads for the post-calibration endpoints (export, correct, validate, report).

use sqlx::SqlitePool;

/// The robot description (JSON) a job was submitted with.
pub async fn job_robot(pool: &SqlitePool, id: i64) -> sqlx::Result<Option<String>> {
    sqlx::query_scalar("SELECT robot FROM jobs WHERE id = ?")
        .bind(id)
        .fetch_optional(pool)
        .await
}
