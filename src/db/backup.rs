//! `kincal db backup` and `kincal db restore` of a SQLite database. A backup is `VACUUM INTO` a
//! new file: one read transaction of the live database, so it is the state of one moment while
//! the server keeps writing (WAL lets its writes go on meanwhile), with every table, index,
//! trigger and the AUTOINCREMENT counters. It is written under a temporary name, synced, checked
//! with `PRAGMA integrity_check`, and only then given its name, which it never takes from an
//! existing file. A restore checks a copy of the backup (integrity, and that this release knows
//! every migration it was made with) before it replaces the target in one rename, and refuses a
//! target a process has open or one that holds data unless told to replace it.
//! PostgreSQL has `pg_dump` and `pg_restore` for this (docs/operations/backups.md).

use sqlx::migrate::Migrator;
use sqlx::sqlite::{SqliteConnectOptions, SqliteConnection};
use sqlx::{ConnectOptions, Connection};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Why a backup or a restore was refused or failed; nothing was replaced.
#[derive(Debug, thiserror::Error)]
pub enum BackupError {
    #[error("no database file at {0}")]
    Missing(PathBuf),
    #[error("{0} exists; a backup is written to a new file and never replaces one")]
    Exists(PathBuf),
    #[error(
        "{0} holds data; give --force to replace it (the service must be stopped; a copy of it first is wise)"
    )]
    NotEmpty(PathBuf),
    #[error(
        "{}: {} exists, so a process has the database open, or it did not close cleanly; stop the service (and let it close the database) before a restore",
        db.display(), side.display()
    )]
    InUse { db: PathBuf, side: PathBuf },
    #[error("{}: integrity check failed: {report}", path.display())]
    Damaged { path: PathBuf, report: String },
    #[error("{0} is not a kincal database (it has no migration table)")]
    NotKincal(PathBuf),
    #[error(
        "{} was made by a newer release (migration {version}, {description}, is unknown here): restore it with that release or a later one",
        path.display()
    )]
    Newer {
        path: PathBuf,
        version: i64,
        description: String,
    },
    #[error(
        "{}: migration {version} differs from this release's, or did not complete: not a backup this release can serve",
        path.display()
    )]
    Changed { path: PathBuf, version: i64 },
    #[error("{path}: {source}", path = path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{0}")]
    Db(#[from] sqlx::Error),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> BackupError + '_ {
    move |source| BackupError::Io {
        path: path.to_owned(),
        source,
    }
}

/// What a backup wrote.
#[derive(Debug, Clone)]
pub struct Backup {
    pub file: PathBuf,
    pub bytes: u64,
}

/// Writes a consistent copy of the live SQLite database `db` to the new file `to`.
pub async fn backup(db: &Path, to: &Path) -> Result<Backup, BackupError> {
    if !db.is_file() {
        return Err(BackupError::Missing(db.to_owned()));
    }
    if to.exists() {
        return Err(BackupError::Exists(to.to_owned()));
    }
    let partial = beside(to, ".partial");
    let _ = std::fs::remove_file(&partial);
    let done = async {
        let mut conn = open(db).await?;
        let copied = sqlx::query("VACUUM INTO $1")
            .bind(partial.to_string_lossy().into_owned())
            .execute(&mut conn)
            .await;
        conn.close().await?;
        copied?;
        sync(&partial)?;
        check(&partial).await?;
        // A hard link does not replace an existing file: a backup started meanwhile under the
        // same name keeps its file.
        std::fs::hard_link(&partial, to).map_err(|e| match e.kind() {
            std::io::ErrorKind::AlreadyExists => BackupError::Exists(to.to_owned()),
            _ => BackupError::Io {
                path: to.to_owned(),
                source: e,
            },
        })?;
        sync_dir(to);
        let bytes = std::fs::metadata(to).map_err(io(to))?.len();
        Ok(Backup {
            file: to.to_owned(),
            bytes,
        })
    }
    .await;
    let _ = std::fs::remove_file(&partial);
    done
}

/// Replaces the SQLite database `to` with the backup `from`, once a copy of it passed
/// [`check`]. A `to` that holds bytes is replaced only with `force`; one with a `-wal`,
/// `-shm` or `-journal` beside it (open in a process, or not closed cleanly) never.
pub async fn restore(from: &Path, to: &Path, force: bool) -> Result<Checked, BackupError> {
    if !from.is_file() {
        return Err(BackupError::Missing(from.to_owned()));
    }
    for side in ["-wal", "-shm", "-journal"] {
        let side = beside(to, side);
        if side.exists() {
            return Err(BackupError::InUse {
                db: to.to_owned(),
                side,
            });
        }
    }
    let holds_data = std::fs::metadata(to).is_ok_and(|m| m.len() > 0);
    if holds_data && !force {
        return Err(BackupError::NotEmpty(to.to_owned()));
    }
    let partial = beside(to, ".restoring");
    let done = async {
        std::fs::copy(from, &partial).map_err(io(&partial))?;
        let checked = check(&partial).await?;
        sync(&partial)?;
        std::fs::rename(&partial, to).map_err(io(to))?;
        sync_dir(to);
        Ok(checked)
    }
    .await;
    if done.is_err() {
        let _ = std::fs::remove_file(&partial);
    }
    done
}

/// What [`check`] found: the backup is sound, and its newest migration.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Checked {
    /// The newest migration applied to it.
    pub version: i64,
    /// Migrations of this release it lacks (the server applies them when it starts).
    pub behind: usize,
}

/// Checks a SQLite database file: `PRAGMA integrity_check` says ok, and every migration it
/// was made with is one of this release's, unchanged and complete.
pub async fn check(path: &Path) -> Result<Checked, BackupError> {
    let mut conn = open(path).await?;
    let checked = check_open(&mut conn, path).await;
    conn.close().await?;
    checked
}

async fn check_open(conn: &mut SqliteConnection, path: &Path) -> Result<Checked, BackupError> {
    let report: Vec<String> = sqlx::query_scalar("PRAGMA integrity_check")
        .fetch_all(&mut *conn)
        .await?;
    if report != ["ok"] {
        return Err(BackupError::Damaged {
            path: path.to_owned(),
            report: report.join("; "),
        });
    }
    let has_table: bool = sqlx::query_scalar(
        "SELECT EXISTS (SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = '_sqlx_migrations')",
    )
    .fetch_one(&mut *conn)
    .await?;
    if !has_table {
        return Err(BackupError::NotKincal(path.to_owned()));
    }
    let applied: Vec<(i64, String, Vec<u8>, bool)> = sqlx::query_as(
        "SELECT version, description, checksum, success FROM _sqlx_migrations ORDER BY version",
    )
    .fetch_all(&mut *conn)
    .await?;
    let known: Migrator = sqlx::migrate!("./migrations/sqlite");
    for (version, description, checksum, success) in &applied {
        let Some(m) = known.iter().find(|m| m.version == *version) else {
            return Err(BackupError::Newer {
                path: path.to_owned(),
                version: *version,
                description: description.clone(),
            });
        };
        if !success || *m.checksum != checksum[..] {
            return Err(BackupError::Changed {
                path: path.to_owned(),
                version: *version,
            });
        }
    }
    let version = applied.last().map_or(0, |a| a.0);
    let behind = known.iter().filter(|m| m.version > version).count();
    Ok(Checked { version, behind })
}

/// One connection to an existing SQLite file, without migrating it (a backup is taken with
/// whatever release serves the file; a restore only checks).
async fn open(path: &Path) -> Result<SqliteConnection, BackupError> {
    let conn = SqliteConnectOptions::new()
        .filename(path)
        .create_if_missing(false)
        .busy_timeout(Duration::from_secs(10))
        .connect()
        .await?;
    Ok(conn)
}

/// `DB` with `suffix` added to its file name: `DB.partial`, SQLite's `DB-wal`.
fn beside(db: &Path, suffix: &str) -> PathBuf {
    let mut name = db.file_name().unwrap_or_default().to_os_string();
    name.push(suffix);
    db.with_file_name(name)
}

fn sync(path: &Path) -> Result<(), BackupError> {
    std::fs::File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(io(path))
}

/// Syncs the directory of `path`, so its new name survives a power cut (where directories can
/// be synced at all).
fn sync_dir(path: &Path) {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && let Ok(d) = std::fs::File::open(dir)
    {
        let _ = d.sync_all();
    }
}
