//! The audit log: one row per write, allowed or refused. Append-only: triggers refuse UPDATE,
//! and DELETE but for the archive's (migrations 0005 and 0007, `db::archive`).

use super::{Db, with_pool};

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

/// Longest request path an entry keeps, in characters (a longer one is cut, with a count).
pub const PATH_CAP: usize = 256;
/// Longest error message an entry keeps.
pub const DETAIL_CAP: usize = 500;
/// Longest of every other text field.
pub const FIELD_CAP: usize = 120;

/// `s` as a terminal or a log may show it: control characters (C0, DEL, C1) and the bidi
/// overrides and isolates written as `\u{..}`, the whole cut at `cap` characters with a note
/// of how many characters of `s` were left out. So a client cannot grow the log by the length
/// of its path, nor forge or hide a line with an escape sequence. Made for reading, not for
/// undoing: applying it again with no cap (`usize::MAX`) changes nothing.
pub fn printable(s: &str, cap: usize) -> String {
    let mut out = String::with_capacity(s.len().min(cap.saturating_add(32)));
    let mut shown = 0;
    for (taken, c) in s.chars().enumerate() {
        let piece = if c.is_control() || is_bidi_control(c) {
            format!("\\u{{{:x}}}", c as u32)
        } else {
            c.to_string()
        };
        let len = piece.chars().count();
        if shown + len > cap {
            let left = s.chars().count() - taken;
            out.push_str(&format!("...(+{left} characters)"));
            break;
        }
        out.push_str(&piece);
        shown += len;
    }
    out
}

pub use crate::dataset::text::is_bidi_control;

impl Entry {
    /// The entry as it is stored: every text field through [`printable`] with its cap.
    pub fn bounded(&self) -> Entry {
        let cap = |s: &str, n| printable(s, n);
        let opt = |s: &Option<String>, n| s.as_deref().map(|s| printable(s, n));
        Entry {
            id: self.id,
            at: cap(&self.at, FIELD_CAP),
            actor: opt(&self.actor, FIELD_CAP),
            role: opt(&self.role, FIELD_CAP),
            action: cap(&self.action, FIELD_CAP),
            method: cap(&self.method, FIELD_CAP),
            path: cap(&self.path, PATH_CAP),
            resource: opt(&self.resource, FIELD_CAP),
            status: self.status,
            outcome: cap(&self.outcome, FIELD_CAP),
            remote: opt(&self.remote, FIELD_CAP),
            forwarded: opt(&self.forwarded, FIELD_CAP),
            detail: opt(&self.detail, DETAIL_CAP),
        }
    }
}

/// Appends an entry (`id` and `at` are set by the database), bounded and escaped
/// ([`Entry::bounded`]) whoever wrote it.
pub async fn append(db: &Db, e: &Entry) -> sqlx::Result<()> {
    insert(db, &e.bounded()).await
}

/// The INSERT of one entry (`id` and `at` set by the database), to execute on a pool or in a
/// transaction (the archive appends its own record in its transaction).
macro_rules! insert_entry {
    ($e:expr) => {{
        let e: &$crate::db::audit::Entry = $e;
        sqlx::query(
            "INSERT INTO audit (actor, role, action, method, path, resource, status, outcome,
                 remote, forwarded, detail)
             VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11)",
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
    }};
}
pub(crate) use insert_entry;

/// Stores an entry as it is.
pub(super) async fn insert(db: &Db, e: &Entry) -> sqlx::Result<()> {
    with_pool!(db, p => insert_entry!(e).execute(p).await.map(|_| ()))
}

/// The outcome words, for filters.
pub const OUTCOMES: [&str; 4] = ["ok", "refused", "rejected", "error"];

/// Checks an outcome filter.
pub fn check_outcome(o: Option<String>) -> Result<Option<String>, String> {
    match o
        .map(|o| o.trim().to_ascii_lowercase())
        .filter(|o| !o.is_empty())
    {
        Some(o) if !OUTCOMES.contains(&o.as_str()) => Err(format!(
            "outcome: unknown '{o}'; use one of {}",
            OUTCOMES.join(", ")
        )),
        o => Ok(o),
    }
}

/// Checks a time filter: it must look like the stored times (`YYYY-MM-DD`, optionally
/// `THH:MM...`, UTC) to compare as text; a trailing `Z` is dropped.
pub fn check_time(what: &str, t: Option<String>) -> Result<Option<String>, String> {
    let Some(t) = t.map(|t| t.trim().to_owned()).filter(|t| !t.is_empty()) else {
        return Ok(None);
    };
    let b = t.as_bytes();
    let date_ok = b.len() >= 10
        && b[..10].iter().enumerate().all(|(i, c)| {
            if i == 4 || i == 7 {
                *c == b'-'
            } else {
                c.is_ascii_digit()
            }
        });
    if !date_ok || (b.len() > 10 && b[10] != b'T') {
        return Err(format!(
            "{what}: '{t}' is not an ISO 8601 UTC time such as 2026-12-13 or 2026-12-13T08:00:00Z"
        ));
    }
    Ok(Some(t.trim_end_matches('Z').to_owned()))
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
pub async fn list(db: &Db, f: &Filter, limit: i64) -> sqlx::Result<Vec<Entry>> {
    // LIKE ignores ASCII case on SQLite and not on PostgreSQL: both sides are lowered.
    with_pool!(db, p => sqlx::query_as(
        "SELECT id, at, actor, role, action, method, path, resource, status, outcome, remote,
                forwarded, detail
         FROM audit
         WHERE ($1 IS NULL OR lower(actor) = lower($1))
           AND ($2 IS NULL OR lower(action) = lower($2) OR lower(action) LIKE lower($2) || '.%')
           AND ($3 IS NULL OR outcome = $3)
           AND ($4 IS NULL OR at >= $4)
           AND ($5 IS NULL OR at < $5)
           AND ($6 IS NULL OR id < $6)
         ORDER BY id DESC LIMIT $7",
    )
    .bind(&f.actor)
    .bind(&f.action)
    .bind(&f.outcome)
    .bind(&f.since)
    .bind(&f.until)
    .bind(f.before)
    .bind(limit)
    .fetch_all(p)
    .await)
}
