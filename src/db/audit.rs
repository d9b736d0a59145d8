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

/// A refused audit filter; the message names it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    #[error("outcome: unknown '{}'; use one of {}", .0.escape_debug(), OUTCOMES.join(", "))]
    Outcome(String),
    #[error(
        "{what}: '{}' is not a date (2026-12-13) or an RFC 3339 time such as \
         2026-12-13T08:00:00Z or 2026-12-13T09:00:00+01:00",
        .given.escape_debug()
    )]
    Time { what: String, given: String },
}

/// Checks an outcome filter.
pub fn check_outcome(o: Option<String>) -> Result<Option<String>, FilterError> {
    match o.map(|o| o.trim().to_ascii_lowercase()) {
        Some(o) if !OUTCOMES.contains(&o.as_str()) => Err(FilterError::Outcome(o)),
        o => Ok(o),
    }
}

/// Checks a time filter and puts it in the stored times' form, to compare as text: a date
/// `YYYY-MM-DD` stays as it is; an RFC 3339 date-time (`2026-12-13T08:00:00Z`, `T` or a space,
/// seconds and fraction optional, `Z` or an offset `+01:00`; none means UTC) becomes UTC
/// `YYYY-MM-DDTHH:MM:SS.fff`.
pub fn check_time(what: &str, t: Option<String>) -> Result<Option<String>, FilterError> {
    let Some(t) = t else {
        return Ok(None);
    };
    utc_text(&t).map(Some).ok_or_else(|| FilterError::Time {
        what: what.to_owned(),
        given: t,
    })
}

/// `t` as stored times read (see `check_time`), or None when it is not a valid date or time.
fn utc_text(t: &str) -> Option<String> {
    let b = t.as_bytes();
    let num = |r: std::ops::Range<usize>| -> Option<i64> {
        let s = b.get(r)?;
        s.iter()
            .all(u8::is_ascii_digit)
            .then(|| std::str::from_utf8(s).ok()?.parse().ok())?
    };
    let (y, mo, d) = (num(0..4)?, num(5..7)?, num(8..10)?);
    if b.get(4) != Some(&b'-') || b.get(7) != Some(&b'-') || !(1..=12).contains(&mo) {
        return None;
    }
    if d < 1 || d > days_in_month(y, mo) {
        return None;
    }
    if b.len() == 10 {
        return Some(t.to_owned());
    }
    if !matches!(b[10], b'T' | b't' | b' ') || b.get(13) != Some(&b':') {
        return None;
    }
    let (h, mi) = (num(11..13)?, num(14..16)?);
    let mut i = 16;
    let mut sec = 0;
    let mut millis = 0;
    if b.get(i) == Some(&b':') {
        sec = num(i + 1..i + 3)?;
        i += 3;
        if b.get(i) == Some(&b'.') {
            let digits = b[i + 1..].iter().take_while(|c| c.is_ascii_digit()).count();
            if digits == 0 {
                return None;
            }
            let frac = &t[i + 1..i + 1 + digits.min(3)];
            millis = format!("{frac:0<3}").parse().ok()?;
            i += 1 + digits;
        }
    }
    if h > 23 || mi > 59 || sec > 60 {
        return None;
    }
    let offset_min = match &t[i..] {
        "" | "Z" | "z" => 0,
        o if o.len() == 6 && matches!(o.as_bytes()[0], b'+' | b'-') && o.as_bytes()[3] == b':' => {
            let (oh, om) = (num(i + 1..i + 3)?, num(i + 4..i + 6)?);
            if oh > 23 || om > 59 {
                return None;
            }
            (oh * 60 + om) * if o.as_bytes()[0] == b'-' { -1 } else { 1 }
        }
        _ => return None,
    };
    // Minutes since 1970 in UTC; a leap second (:60) counts as the last of its minute.
    let minutes = (days_from_civil(y, mo, d) * 24 + h) * 60 + mi - offset_min;
    let (days, m) = (minutes.div_euclid(1440), minutes.rem_euclid(1440));
    let (y, mo, d) = civil_from_days(days);
    if !(0..=9999).contains(&y) {
        return None;
    }
    Some(format!(
        "{y:04}-{mo:02}-{d:02}T{:02}:{:02}:{:02}.{millis:03}",
        m / 60,
        m % 60,
        sec.min(59)
    ))
}

fn days_in_month(y: i64, m: i64) -> i64 {
    match m {
        2 if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    }
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (m + if m > 2 { -3 } else { 9 }) + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The inverse of `days_from_civil`.
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (yoe + era * 400 + i64::from(m <= 2), m, d)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn t(s: &str) -> Option<String> {
        check_time("since", Some(s.into())).unwrap()
    }

    #[test]
    fn time_filters_take_dates_and_rfc3339_times_in_any_offset() {
        // Offsets move the time to UTC, across days, months and years; a leap second counts
        // as the last of its minute.
        for (given, stored) in [
            ("2026-12-13", "2026-12-13"),
            ("2026-12-13T08:00", "2026-12-13T08:00:00.000"),
            ("2026-12-13t08:00:05.5z", "2026-12-13T08:00:05.500"),
            ("2026-12-13 08:00:05.123456Z", "2026-12-13T08:00:05.123"),
            ("2026-12-13T09:30:00+01:30", "2026-12-13T08:00:00.000"),
            ("2026-12-31T23:00:00-02:00", "2027-01-01T01:00:00.000"),
            ("2024-03-01T00:10:00+00:20", "2024-02-29T23:50:00.000"),
            ("1970-01-01T00:00:00Z", "1970-01-01T00:00:00.000"),
            ("2016-12-31T23:59:60Z", "2016-12-31T23:59:59.000"),
        ] {
            assert_eq!(t(given).as_deref(), Some(stored), "{given}");
        }
        #[rustfmt::skip]
        let bad = [
            "yesterday", "2026-13-01", "2026-02-30", "2025-02-29", "2026-12-13T24:00",
            "2026-12-13T08", "2026-12-13T08:00:00+1", "2026-12-13T08:00:00.Z",
            "0000-01-01T00:00:00+00:01", "2026-12-13T08:00:00Zjunk", "٢٠٢٦-12-13", "",
            " 2026-12-13",
        ];
        for bad in bad {
            let e = check_time("since", Some(bad.into()))
                .unwrap_err()
                .to_string();
            assert!(e.starts_with("since: '"), "{bad}: {e}");
        }
    }

    #[test]
    fn days_and_civil_dates_are_inverse() {
        for z in (-800_000..3_000_000).step_by(997) {
            let (y, m, d) = civil_from_days(z);
            assert_eq!(days_from_civil(y, m, d), z);
            assert!((1..=days_in_month(y, m)).contains(&d));
        }
        assert_eq!(days_from_civil(2000, 3, 1), 11_017);
    }
}
