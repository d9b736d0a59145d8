//! Audit retention: the one way an audit entry leaves the database. `kincal audit archive` and
//! `serve --audit-keep-days` write the entries before a date to a new JSON-lines file (one
//! [`Entry`] per line, as `kincal audit --json` prints them), then remove them and append a
//! record of the archive itself, in one transaction. The removal passes the append-only trigger
//! only through migration 0007's guard row, set and cleared inside that transaction.
//!
//! The file is written and synced before the entries are removed: if anything fails after it
//! was created, the file is deleted and the log is left as it was; if the process dies between
//! the two, the entries are in the file and still in the log (the next archive writes them
//! again, to another file), never in neither.

use super::audit::{Entry, insert_entry};
use super::dialect::begin_checked_write;
use super::{Db, with_pool};
use std::path::{Path, PathBuf};
use tokio::io::AsyncWriteExt;

/// Entries read (and written) per round trip.
const PAGE: i64 = 1000;

/// Why nothing was archived.
#[derive(Debug, thiserror::Error)]
pub enum ArchiveError {
    #[error("{0} exists; the archive writes a new file and never replaces one")]
    Exists(PathBuf),
    #[error("--before {before} is later than now ({now}): only past entries are archived")]
    Future { before: String, now: String },
    #[error("writing {path}: {source}")]
    File {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("the database: {0}")]
    Db(#[from] sqlx::Error),
    #[error("removed {removed} entries but wrote {written}; nothing was removed")]
    Mismatch { written: u64, removed: u64 },
}

/// Who archives, for the record the archive leaves in the log.
#[derive(Debug, Clone)]
pub struct Archivist {
    /// `cli:USER` for the command, `(server)` for the periodic sweep.
    pub actor: String,
    /// The command line, or what the sweep is.
    pub path: String,
    /// `cli`, or the sweep's host.
    pub remote: String,
}

/// What an archive did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Archived {
    pub entries: u64,
    pub file: PathBuf,
}

/// Moves the entries before `before` (stored text, compared as text: `2026-12-13` means before
/// that day's midnight UTC) to the new file `to`. `None` when there are none: then no file is
/// made and nothing is recorded.
pub async fn archive(
    db: &Db,
    before: &str,
    to: &Path,
    by: &Archivist,
) -> Result<Option<Archived>, ArchiveError> {
    refuse(db, before, to).await?;
    let mut created = false;
    let done: Result<Option<u64>, ArchiveError> = with_pool!(db, p => async {
        let mut tx = begin_checked_write(db.dialect(), p).await?;
        let count: i64 = sqlx::query_scalar("SELECT COUNT(*) FROM audit WHERE at < $1")
            .bind(before)
            .fetch_one(&mut *tx)
            .await?;
        if count == 0 {
            return Ok(None);
        }
        let mut file = JsonLines::create(to).await?;
        created = true;
        let mut after = 0i64;
        loop {
            let page: Vec<Entry> = sqlx::query_as(
                "SELECT id, at, actor, role, action, method, path, resource, status, outcome,
                        remote, forwarded, detail
                 FROM audit WHERE at < $1 AND id > $2 ORDER BY id LIMIT $3",
            )
            .bind(before)
            .bind(after)
            .bind(PAGE)
            .fetch_all(&mut *tx)
            .await?;
            let Some(last) = page.last() else { break };
            after = last.id;
            file.write(&page).await?;
        }
        let written = file.finish().await?;
        sqlx::query("INSERT INTO audit_archive_guard (id, before) VALUES (1, $1)")
            .bind(before)
            .execute(&mut *tx)
            .await?;
        let removed = sqlx::query("DELETE FROM audit WHERE at < $1")
            .bind(before)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        sqlx::query("DELETE FROM audit_archive_guard").execute(&mut *tx).await?;
        if removed != written {
            return Err(ArchiveError::Mismatch { written, removed });
        }
        let record = record(by, written, before, to).bounded();
        insert_entry!(&record).execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(Some(written))
    }
    .await);
    match done {
        Ok(Some(entries)) => Ok(Some(Archived {
            entries,
            file: to.to_owned(),
        })),
        Ok(None) => Ok(None),
        Err(e) => {
            // The transaction rolled back: the log keeps the entries, the file goes.
            if created {
                let _ = tokio::fs::remove_file(to).await;
            }
            Err(e)
        }
    }
}

/// Refuses an existing file and a date in the future.
async fn refuse(db: &Db, before: &str, to: &Path) -> Result<(), ArchiveError> {
    if to.exists() {
        return Err(ArchiveError::Exists(to.to_owned()));
    }
    let now: String = with_pool!(db, p => sqlx::query_scalar(db.sql("SELECT {NOW}"))
        .fetch_one(p)
        .await)?;
    if before > now.as_str() {
        return Err(ArchiveError::Future {
            before: before.to_owned(),
            now,
        });
    }
    Ok(())
}

/// The entry the archive leaves: who, when (its `at`), how many, up to which date, the file.
fn record(by: &Archivist, entries: u64, before: &str, to: &Path) -> Entry {
    Entry {
        actor: Some(by.actor.clone()),
        action: "audit.archive".into(),
        method: "CLI".into(),
        path: by.path.clone(),
        resource: Some("audit".into()),
        status: 0,
        outcome: "ok".into(),
        remote: Some(by.remote.clone()),
        detail: Some(format!(
            "archived {entries} entries before {before} to {}",
            to.display()
        )),
        ..Default::default()
    }
}

/// A new file of JSON lines, synced (and its directory) when finished.
struct JsonLines {
    path: PathBuf,
    out: tokio::io::BufWriter<tokio::fs::File>,
    lines: u64,
}

impl JsonLines {
    async fn create(path: &Path) -> Result<Self, ArchiveError> {
        let file = tokio::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .await
            .map_err(|source| match source.kind() {
                std::io::ErrorKind::AlreadyExists => ArchiveError::Exists(path.to_owned()),
                _ => ArchiveError::File {
                    path: path.to_owned(),
                    source,
                },
            })?;
        Ok(JsonLines {
            path: path.to_owned(),
            out: tokio::io::BufWriter::new(file),
            lines: 0,
        })
    }

    fn failed(&self, source: std::io::Error) -> ArchiveError {
        ArchiveError::File {
            path: self.path.clone(),
            source,
        }
    }

    async fn write(&mut self, entries: &[Entry]) -> Result<(), ArchiveError> {
        let mut text = String::new();
        for e in entries {
            text += &serde_json::to_string(e).map_err(|e| self.failed(e.into()))?;
            text.push('\n');
        }
        self.out
            .write_all(text.as_bytes())
            .await
            .map_err(|e| self.failed(e))?;
        self.lines += entries.len() as u64;
        Ok(())
    }

    /// Flushes and syncs the file and its directory; the number of lines written.
    async fn finish(mut self) -> Result<u64, ArchiveError> {
        self.out.flush().await.map_err(|e| self.failed(e))?;
        self.out
            .get_mut()
            .sync_all()
            .await
            .map_err(|e| self.failed(e))?;
        if let Some(dir) = self.path.parent().filter(|d| !d.as_os_str().is_empty()) {
            // A directory cannot be synced everywhere; the file itself is.
            if let Ok(d) = tokio::fs::File::open(dir).await {
                let _ = d.sync_all().await;
            }
        }
        Ok(self.lines)
    }
}

/// The file the periodic sweep writes the entries before `before` (`YYYY-MM-DD`) to: in `dir`,
/// `kincal-audit-before-DATE.jsonl`, or with `-2`, `-3`, ... when that name is taken.
pub fn sweep_file(dir: &Path, before: &str) -> PathBuf {
    let first = dir.join(format!("kincal-audit-before-{before}.jsonl"));
    if !first.exists() {
        return first;
    }
    (2u32..)
        .map(|n| dir.join(format!("kincal-audit-before-{before}-{n}.jsonl")))
        .find(|p| !p.exists())
        .expect("a free name")
}

/// The date (`YYYY-MM-DD`, UTC) `days` days ago: `serve --audit-keep-days` archives the entries
/// before it.
pub async fn days_ago(db: &Db, days: u32) -> sqlx::Result<String> {
    let sql = format!("SELECT {}", db.dialect().seconds_ago());
    let at: String = with_pool!(db, p => sqlx::query_scalar(sqlx::AssertSqlSafe(sql.clone()))
        .bind(f64::from(days) * 86_400.0)
        .fetch_one(p)
        .await)?;
    Ok(at.chars().take(10).collect())
}
