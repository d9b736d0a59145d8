//! Reads for the post-calibration endpoints (export, correct, validate, report).

use super::{Db, with_pool};

/// The robot description (JSON) a job was submitted with.
pub async fn job_robot(db: &Db, id: i64) -> sqlx::Result<Option<String>> {
    with_pool!(db, p => sqlx::query_scalar("SELECT robot FROM jobs WHERE id = $1")
        .bind(id)
        .fetch_optional(p)
        .await)
}
