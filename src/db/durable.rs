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
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, LazyLock, Mutex};
use tokio::sync::Notify;

/// The fsync state of one database file's log.
struct Log {
    wal: PathBuf,
    counts: Mutex<Counts>,
    /// One fsync at a time; the others wait for it and are usually covered by it.
    turn: tokio::sync::Mutex<()>,
    /// Woken when a commit returns (a barrier may be waiting for it).
    returned: Notify,
}

#[derive(Default)]
struct Counts {
    /// Commits begun; each takes the next number before it starts.
    started: u64,
    /// The numbers of those that have not returned yet.
    running: BTreeSet<u64>,
    /// fsyncs begun, and the number of the last that ended (they run one at a time, in order).
    fsyncs_begun: u64,
    fsyncs_ended: u64,
    /// `fsyncs_begun` when the last commit returned: an fsync numbered above it covers every
    /// commit that has returned.
    last_return: Option<u64>,
}

static LOGS: LazyLock<Mutex<HashMap<PathBuf, Arc<Log>>>> = LazyLock::new(Default::default);

fn log_of(db: &Db) -> Option<Arc<Log>> {
    let Db::Sqlite(p) = db else { return None };
    let options = p.connect_options();
    let file = options.get_filename();
    let mut logs = LOGS.lock().unwrap_or_else(|e| e.into_inner());
    let log = logs.entry(file.to_path_buf()).or_insert_with(|| {
        let mut wal = file.as_os_str().to_owned();
        wal.push("-wal");
        Arc::new(Log {
            wal: wal.into(),
            counts: Mutex::default(),
            turn: tokio::sync::Mutex::new(()),
            returned: Notify::new(),
        })
    });
    Some(log.clone())
}

impl Log {
    fn counts(&self) -> std::sync::MutexGuard<'_, Counts> {
        self.counts.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Returns once an fsync numbered above `after` has ended: one that began after whatever
    /// the caller needs on disk had returned.
    async fn fsync_after(&self, after: u64) -> std::io::Result<()> {
        if self.counts().fsyncs_ended > after {
            return Ok(());
        }
        let _turn = self.turn.lock().await;
        {
            let mut c = self.counts();
            if c.fsyncs_ended > after {
                return Ok(());
            }
            c.fsyncs_begun += 1;
        }
        let wal = self.wal.clone();
        let synced = tokio::task::spawn_blocking(move || sync_file(&wal))
            .await
            .map_err(std::io::Error::other)
            .and_then(|r| r);
        let mut c = self.counts();
        match synced {
            Ok(()) => c.fsyncs_ended = c.fsyncs_begun,
            // Not counted as ended: the next caller tries again.
            Err(e) => {
                c.fsyncs_begun -= 1;
                return Err(e);
            }
        }
        Ok(())
    }
}

/// A commit at `synchronous = NORMAL` about to run: begin it with `begin`, and call `returned`
/// once it has, whatever its outcome. Dropped without that (a cancelled request), it counts
/// as returned, so it never holds up a barrier.
#[must_use = "call `returned` after the commit"]
pub(crate) struct Commit {
    log: Option<(Arc<Log>, u64)>,
}

/// A commit that returned and is not yet known to be on disk; `durable` makes it so.
#[must_use = "a commit is durable only once `durable` has returned"]
pub(crate) struct Pending {
    /// The log, and the fsyncs begun when the commit returned.
    log: Option<(Arc<Log>, u64)>,
}

/// Numbers a commit at `synchronous = NORMAL` on `db` that is about to run.
pub(crate) fn begin(db: &Db) -> Commit {
    Commit {
        log: log_of(db).map(|log| {
            let n = {
                let mut c = log.counts();
                c.started += 1;
                let n = c.started;
                c.running.insert(n);
                n
            };
            (log, n)
        }),
    }
}

impl Commit {
    fn end(&mut self) -> Option<(Arc<Log>, u64)> {
        let (log, n) = self.log.take()?;
        let begun = {
            let mut c = log.counts();
            c.running.remove(&n);
            c.last_return = Some(c.fsyncs_begun);
            c.fsyncs_begun
        };
        log.returned.notify_waiters();
        Some((log, begun))
    }

    /// The commit has returned.
    pub(crate) fn returned(mut self) -> Pending {
        Pending { log: self.end() }
    }
}

impl Drop for Commit {
    fn drop(&mut self) {
        self.end();
    }
}

impl Pending {
    /// Returns once the commit is on disk: at once if an fsync that began after it returned has
    /// ended, else after the next one (which this call may run, for every commit waiting).
    pub(crate) async fn durable(self) -> std::io::Result<()> {
        match self.log {
            Some((log, after)) => log.fsync_after(after).await,
            None => Ok(()),
        }
    }
}

/// Returns once every commit that began before this call is on disk. A read that may have seen
/// a commit not yet synced (a job's end, which the worker commits at `NORMAL`) calls it before
/// answering, so nothing is shown that a power cut could take back. At once when no such
/// commit is waiting for its fsync.
pub(crate) async fn barrier(db: &Db) -> std::io::Result<()> {
    let Some(log) = log_of(db) else {
        return Ok(());
    };
    let need = log.counts().started;
    loop {
        let returned = log.returned.notified();
        tokio::pin!(returned);
        returned.as_mut().enable();
        let after = {
            let c = log.counts();
            if c.running.first().is_none_or(|&first| first > need) {
                // Every commit up to `need` has returned: an fsync after the last return
                // covers them all.
                match c.last_return {
                    Some(after) if c.fsyncs_ended <= after => Some(after),
                    _ => return Ok(()),
                }
            } else {
                None
            }
        };
        match after {
            Some(after) => return log.fsync_after(after).await,
            None => returned.await,
        }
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

    async fn sqlite(dir: &tempfile::TempDir) -> (Db, Arc<Log>) {
        let db = crate::db::connect(&crate::db::Location::File(dir.path().join("t.db")))
            .await
            .unwrap();
        let log = log_of(&db).unwrap();
        (db, log)
    }

    fn fsyncs(log: &Log) -> u64 {
        log.counts().fsyncs_ended
    }

    #[tokio::test]
    async fn one_fsync_covers_every_commit_that_returned_before_it() {
        let dir = tempfile::tempdir().unwrap();
        let (db, log) = sqlite(&dir).await;
        let (a, b) = (begin(&db).returned(), begin(&db).returned());
        a.durable().await.unwrap();
        assert_eq!(fsyncs(&log), 1);
        b.durable().await.unwrap();
        assert_eq!(fsyncs(&log), 1, "the first fsync covered both commits");
        barrier(&db).await.unwrap();
        assert_eq!(
            fsyncs(&log),
            1,
            "nothing unsynced: a barrier answers at once"
        );
        let c = begin(&db).returned();
        barrier(&db).await.unwrap();
        assert_eq!(fsyncs(&log), 2, "a barrier syncs what returned");
        c.durable().await.unwrap();
        assert_eq!(fsyncs(&log), 2);
    }

    #[tokio::test]
    async fn a_commit_is_durable_without_waiting_for_one_still_running() {
        let dir = tempfile::tempdir().unwrap();
        let (db, log) = sqlite(&dir).await;
        let running = begin(&db);
        begin(&db).returned().durable().await.unwrap();
        assert_eq!(fsyncs(&log), 1);
        // A barrier waits for the running commit, then for an fsync after it.
        let barrier = tokio::spawn({
            let db = db.clone();
            async move { barrier(&db).await }
        });
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        assert!(
            !barrier.is_finished(),
            "answered before a commit it may show returned"
        );
        let pending = running.returned();
        barrier.await.unwrap().unwrap();
        assert_eq!(fsyncs(&log), 2);
        pending.durable().await.unwrap();
        assert_eq!(fsyncs(&log), 2, "the barrier's fsync covered it");
    }

    #[tokio::test]
    async fn a_commit_dropped_before_it_returned_holds_up_nobody() {
        let dir = tempfile::tempdir().unwrap();
        let (db, _log) = sqlite(&dir).await;
        drop(begin(&db));
        tokio::time::timeout(std::time::Duration::from_secs(5), barrier(&db))
            .await
            .expect("the barrier waited for a dropped commit")
            .unwrap();
    }

    #[test]
    fn a_log_that_is_gone_has_nothing_to_sync() {
        let dir = tempfile::tempdir().unwrap();
        assert!(sync_file(&dir.path().join("none-wal")).is_ok());
        std::fs::write(dir.path().join("x-wal"), b"frames").unwrap();
        assert!(sync_file(&dir.path().join("x-wal")).is_ok());
    }
}
