//! The audit log: one row per write, allowed or refused. Append-only (triggers refuse UPDATE
//! and DELETE; see migration 0005).

use sqlx::SqlitePool;

#[derive(Debug, Clone, Default, serde::Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Entry {
    pub id: i64,
    /// When (UTC, ISO 8601).
    pub at: String,
    /// Who: a user's name, `(token)` for the bootstrap token, null when unknown (no or a bad
    /// token) or when accounts are off.
    pub actor: Option<String>,
    /// The actor's role at the time.
    pub role: Option<String>,
    /// What, e.g. `job.create`, `dataset.delete`, `user.revoke`.
    pub action: String,
    pub method: String,
    pub path: String,
    /// Which resource, e.g. `job 12`, `robot MyArm`, `user ana`.
    pub resource: Option<String>,
    /// The HTTP status answered (0 for a CLI action).
    pub status: i64,
    /// ok (2xx), refused (401, 403), rejected (other 4xx) or error (5xx).
    pub outcome: String,
    /// From where: the peer address (`cli` for a command on the server's machine).
    pub remote: Option<String>,
    /// The request's X-Forwarded-For as sent (from a proxy, or forged: not trusted).
    pub forwarded: Option<String>,
    /// The error message of a refused or failed write.
    pub detail: Option<String>,
}

/// The outcome word of a status.
pub fn outcome(status: u16) -> &'static str {
    match status {
        0..=399 => "ok",
        401 | 403 => "refused",
        400..=499 => "rejected",
        _ => "error",
    }
}

/// Appends an entry (`id` and `at` are set by the database).
pub async fn append(pool: &SqlitePool, e: &Entry) -> sqlx::Result<()> {
    sqlx::query(
        "INSERT INTO audit (actor, role, action, method, path, resource, status, outcome, remote,
             forwarded, detail)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
    )
    .bind(&e.actor)
    .bind(&e.role)
    .bind(&e.action)
    .bind(&e.method)
    .bind(&e.path)
    .bind(&e.resource)
    .bind(e.status)
    .bind(&e.outcome)
    .bind(&e.remote)
    .bind(&e.forwarded)
    .bind(&e.detail)
    .execute(pool)
    .await
    .map(|_| ())
}

/// What to list: every field optional.
#[derive(Debug, Default, Clone)]
pub struct Filter {
    pub actor: Option<String>,
    /// An action, or its resource kind alone (`job` matches `job.create`, `job.cancel`, ...).
    pub action: Option<String>,
    pub outcome: Option<String>,
    /// Entries at or after this time (ISO 8601, compared as text: `2026-12-13` works).
    pub since: Option<String>,
    /// Entries before this time.
    pub until: Option<String>,
    /// Entries with an id below this (the cursor of the previous page).
    pub before: Option<i64>,
}

/// A page of entries, newest first.
pub async fn list(pool: &SqlitePool, f: &Filter, limit: i64) -> sqlx::Result<Vec<Entry>> {
    sqlx::query_as(
        "SELECT id, at, actor, role, action, method, path, resource, status, outcome, remote,
                forwarded, detail
         FROM audit
         WHERE (?1 IS NULL OR actor = ?1 COLLATE NOCASE)
           AND (?2 IS NULL OR action = ?2 OR action LIKE ?2 || '.%')
           AND (?3 IS NULL OR outcome = ?3)
           AND (?4 IS NULL OR at >= ?4)
           AND (?5 IS NULL OR at < ?5)
           AND (?6 IS NULL OR id < ?6)
         ORDER BY id DESC LIMIT ?7",
    )
    .bind(&f.actor)
    .bind(&f.action)
    .bind(&f.outcome)
    .bind(&f.since)
    .bind(&f.until)
    .bind(f.before)
    .bind(limit)
    .fetch_all(pool)
    .await
}
