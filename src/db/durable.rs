//! Group commit on SQLite. A durable write (a submitted job) commits at `synchronous = NORMAL`,
//! which writes its frames to the log without an fsync and without holding the write lock for
//! one, and then waits in `durable` for an fsync of the log that began after its commit
//! returned. One fsync so covers every commit that returned before it began: eight submissions
//! at once cost one or two fsyncs instead of eight, and other writers never wait behind a disk
//! flush. An answer that says "stored" (a 202) is given only after `durable`, so it means what
//! `synchronous = FULL` meant: the row survives a power cut. (A process crash loses nothing at
//! either level: the frames are in the operating system's cache.)
//!
//! Why an fsync of the log file is enough: in WAL mode a commit is the frames it appended to
//! `FILE-wal`; SQLite's own FULL level is exactly an fsync of that file at each commit. The file
//! is opened afresh for each fsync, since SQLite deletes it when its last connection closes (after
//! checkpointing it into the database file and syncing that file, so a log that is gone holds
//! nothing unsynced) and a checkpoint may restart it.
//!
//! PostgreSQL commits durably by itself (and groups commits on its own): there `durable` does
//! nothing.

use super::Db;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, LazyLock, Mutex};

/// The fsync state of one database file's log.
struct Log {
    wal: PathBuf,
    /// Commits that returned (each takes the next number once it has).
    committed: AtomicU64,
    /// Every commit numbered up to this is on disk.
    synced: AtomicU64,
    /// One fsync at a time; the others wait for it and are usually covered by it.
    turn: tokio::sync::Mutex<()>,
}

static LOGS: LazyLock<Mutex<HashMap<PathBuf, Arc<Log>>>> = LazyLock::new(Default::default);

fn log_of(file: &Path) -> Arc<Log> {
    let mut logs = LOGS.lock().unwrap_or_else(|e| e.into_inner());
    logs.entry(file.to_path_buf())
        .or_insert_with(|| {
            let mut wal = file.as_os_str().to_owned();
            wal.push("-wal");
            Arc::new(Log {
                wal: wal.into(),
                committed: AtomicU64::new(0),
                synced: AtomicU64::new(0),
                turn: tokio::sync::Mutex::new(()),
            })
        })
        .clone()
}

/// A commit that returned and is not yet known to be on disk; `durable` makes it so.
#[must_use = "a commit is durable only once `durable` has returned"]
pub(crate) struct Pending {
    log: Option<(Arc<Log>, u64)>,
}

/// Marks a commit at `synchronous = NORMAL` that just returned on `db`.
pub(crate) fn committed(db: &Db) -> Pending {
    match db {
        Db::Sqlite(p) => {
            let log = log_of(p.connect_options().get_filename());
            let n = log.committed.fetch_add(1, Ordering::AcqRel) + 1;
            Pending {
                log: Some((log, n)),
            }
        }
        Db::Postgres(_) => Pending { log: None },
    }
}

impl Pending {
    /// Returns once the commit is on disk: at once if an fsync that began after it has ended,
    /// else after the next one (which this call may run).
    pub(crate) async fn durable(self) -> std::io::Result<()> {
        let Some((log, n)) = self.log else {
            return Ok(());
        };
        if log.synced.load(Ordering::Acquire) >= n {
            return Ok(());
        }
        let _turn = log.turn.lock().await;
        if log.synced.load(Ordering::Acquire) >= n {
            return Ok(());
        }
        // Every commit numbered up to `upto` returned before this fsync begins.
        let upto = log.committed.load(Ordering::Acquire);
        let wal = log.wal.clone();
        tokio::task::spawn_blocking(move || sync_file(&wal))
            .await
            .map_err(std::io::Error::other)??;
        log.synced.fetch_max(upto, Ordering::AcqRel);
        Ok(())
    }
}

/// fsync of `path`'s data; a file that is gone had nothing left to sync (see the module doc).
fn sync_file(path: &Path) -> std::io::Result<()> {
    match std::fs::File::open(path) {
        Ok(f) => f.sync_data(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn one_fsync_covers_every_commit_that_returned_before_it() {
        let dir = tempfile::tempdir().unwrap();
        let db = crate::db::connect(&crate::db::Location::File(dir.path().join("t.db")))
            .await
            .unwrap();
        let Db::Sqlite(pool) = &db else {
            unreachable!()
        };
        let log = log_of(pool.connect_options().get_filename());
        let before = log.synced.load(Ordering::Acquire);
        let (a, b) = (committed(&db), committed(&db));
        a.durable().await.unwrap();
        let after = log.synced.load(Ordering::Acquire);
        assert_eq!(after, before + 2, "the first fsync covered both commits");
        b.durable().await.unwrap();
        assert_eq!(
            log.synced.load(Ordering::Acquire),
            after,
            "the second needed no fsync of its own"
        );
        let c = committed(&db);
        c.durable().await.unwrap();
        assert_eq!(log.synced.load(Ordering::Acquire), after + 1);
    }

    #[test]
    fn a_log_that_is_gone_has_nothing_to_sync() {
        let dir = tempfile::tempdir().unwrap();
        assert!(sync_file(&dir.path().join("none-wal")).is_ok());
        std::fs::write(dir.path().join("x-wal"), b"frames").unwrap();
        assert!(sync_file(&dir.path().join("x-wal")).is_ok());
    }
}
