//! Wake-ups across processes on PostgreSQL. Migration 0001's trigger announces every committed
//! change of a job on `kincal_jobs`, and a job that became queued on `kincal_queue`; each
//! process LISTENs to both, so an API node drops its cached job views at once when another node
//! wrote (a poll on node B sees node A's write), and an idle worker claims a new job at once
//! instead of polling for it. On SQLite there is no such channel: there, processes that share a
//! file fall back on the view cache's short lifetime and the worker's idle poll.

use super::Db;
use sqlx::postgres::PgListener;
use std::time::Duration;

pub const JOBS: &str = "kincal_jobs";
pub const QUEUE: &str = "kincal_queue";

/// Pause before listening again after the connection could not be made.
const RETRY: Duration = Duration::from_secs(1);

/// On PostgreSQL, starts the listener: `wake` is called when a job became queued (and after any
/// gap in listening, when one may have been missed), and every job change counts as a job write
/// of this process (`jobs::writes`), which retires cached views. `None` on SQLite.
pub fn listen(
    db: &Db,
    wake: impl Fn() + Send + Sync + 'static,
) -> Option<tokio::task::JoinHandle<()>> {
    let Db::Postgres(pool) = db else { return None };
    let pool = pool.clone();
    Some(tokio::spawn(async move {
        loop {
            match PgListener::connect_with(&pool).await {
                Ok(mut listener) => {
                    if let Err(e) = listener.listen_all([JOBS, QUEUE]).await {
                        tracing::warn!(error = %e, "LISTEN failed; retrying");
                    } else {
                        // Whatever happened before this point was not heard.
                        missed(&wake);
                        loop {
                            match listener.try_recv().await {
                                Ok(Some(n)) if n.channel() == QUEUE => wake(),
                                Ok(Some(_)) => {
                                    super::jobs::wrote(());
                                }
                                // The connection dropped; the next call reconnects and listens
                                // again, and what was sent meanwhile is lost.
                                Ok(None) => missed(&wake),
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
            missed(&wake);
            tokio::time::sleep(RETRY).await;
        }
    }))
}

/// After a gap: any cached view may be stale and any job may be queued.
fn missed(wake: &impl Fn()) {
    super::jobs::wrote(());
    wake();
}
