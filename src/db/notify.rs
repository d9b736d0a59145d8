//! Wake-ups across processes on PostgreSQL. Migration 0001's trigger announces every committed
//! change of a job on `kincal_jobs`, a job that became queued on `kincal_queue`, and a cancel
//! asked of a running job on `kincal_cancel`; each process LISTENs to all three, so an API node
//! drops its cached job views at once when another node wrote (a poll on node B sees node A's
//! write), an idle worker claims a new job at once instead of polling for it, and a worker stops
//! a job cancelled through another node at once instead of at its next heartbeat. On SQLite
//! there is no such channel: there, processes that share a file fall back on the view cache's
//! short lifetime, the worker's idle poll and the heartbeat.

use super::Db;
use sqlx::postgres::PgListener;
use std::time::Duration;

pub const JOBS: &str = "kincal_jobs";
pub const QUEUE: &str = "kincal_queue";
pub const CANCEL: &str = "kincal_cancel";

/// Pause before listening again after the connection could not be made.
const RETRY: Duration = Duration::from_secs(1);

/// What a process does with what it hears.
pub struct Handlers {
    /// A job became queued (or one may have been missed).
    pub wake: Box<dyn Fn() + Send + Sync>,
    /// A cancel was asked of running job `id` (the row id).
    pub cancel: Box<dyn Fn(i64) + Send + Sync>,
}

/// On PostgreSQL, starts the listener: `on.wake` is called when a job became queued (and after
/// any gap in listening, when one may have been missed), `on.cancel` when a running job is to
/// stop, and every job change counts as a job write of this process (`jobs::writes`), which
/// retires cached views. `None` on SQLite. (A cancel missed in a gap still reaches its job at
/// the next heartbeat, which reads the flag.)
pub fn listen(db: &Db, on: Handlers) -> Option<tokio::task::JoinHandle<()>> {
    let Db::Postgres(pool) = db else { return None };
    let pool = pool.clone();
    Some(tokio::spawn(async move {
        loop {
            match PgListener::connect_with(&pool).await {
                Ok(mut listener) => {
                    if let Err(e) = listener.listen_all([JOBS, QUEUE, CANCEL]).await {
                        tracing::warn!(error = %e, "LISTEN failed; retrying");
                    } else {
                        // Whatever happened before this point was not heard.
                        missed(&on);
                        loop {
                            match listener.try_recv().await {
                                Ok(Some(n)) if n.channel() == QUEUE => (on.wake)(),
                                Ok(Some(n)) if n.channel() == CANCEL => {
                                    if let Ok(id) = n.payload().parse() {
                                        (on.cancel)(id);
                                    }
                                }
                                Ok(Some(_)) => {
                                    super::jobs::wrote(());
                                }
                                // The connection dropped; the next call reconnects and listens
                                // again, and what was sent meanwhile is lost.
                                Ok(None) => missed(&on),
                                Err(e) => {
                                    tracing::warn!(error = %e, "listening for job changes failed; reconnecting");
                                    break;
                                }
                            }
                        }
                    }
                }
                Err(e) => {
                    tracing::warn!(error = %e, "cannot connect to listen for job changes; retrying")
                }
            }
            missed(&on);
            tokio::time::sleep(RETRY).await;
        }
    }))
}

/// After a gap: any cached view may be stale and any job may be queued.
fn missed(on: &Handlers) {
    super::jobs::wrote(());
    (on.wake)();
}
