//! The API's synchronous computations (target correction, validation, exports, reports, CSV
//! parsing): a pool of low-priority threads behind a semaphore, so they never starve the HTTP
//! side and never pile up. A request that finds every slot busy gets 503 with `Retry-After`; a
//! computation is told to stop (its cancel flag) as soon as its request ends, whether the
//! client went away or the request timeout answered 408.

use super::error::{ApiError, ApiResult};
use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use tokio::sync::{Semaphore, oneshot};

pub struct Compute {
    slots: Arc<Semaphore>,
    capacity: usize,
    pool: Option<rayon::ThreadPool>,
}

/// Seconds a client is asked to wait before retrying when every slot is busy.
pub const RETRY_AFTER_SECS: u64 = 1;

impl Compute {
    /// `capacity` computations at once, each on one of as many low-priority threads.
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(capacity)
            .thread_name(|i| format!("kincal-sync-{i}"))
            .start_handler(|_| crate::worker::lower_compute_priority())
            .build()
            .map_err(|e| tracing::warn!(error = %e, "no low-priority pool; using tokio's"))
            .ok();
        Compute {
            slots: Arc::new(Semaphore::new(capacity)),
            capacity,
            pool,
        }
    }

    /// Computations running now.
    pub fn running(&self) -> usize {
        self.capacity - self.slots.available_permits()
    }

    /// Runs `work` with a cancel flag that is set once this future is dropped (the request
    /// ended); the slot is held until `work` returns, so a stopped computation frees it only
    /// when it has really stopped.
    pub async fn run<T, F>(&self, what: &str, work: F) -> ApiResult<T>
    where
        T: Send + 'static,
        F: FnOnce(&AtomicBool) -> T + Send + 'static,
    {
        let permit = self.slots.clone().try_acquire_owned().map_err(|_| {
            ApiError::Busy(format!(
                "the server is busy with {} other computations; retry in {RETRY_AFTER_SECS} s",
                self.capacity
            ))
        })?;
        let cancel = Arc::new(AtomicBool::new(false));
        let _guard = CancelOnDrop(cancel.clone());
        let (tx, rx) = oneshot::channel();
        let job = move || {
            let out = std::panic::catch_unwind(AssertUnwindSafe(|| work(&cancel)));
            drop(permit);
            let _ = tx.send(out);
        };
        match &self.pool {
            Some(pool) => pool.spawn(job),
            None => drop(tokio::task::spawn_blocking(job)),
        }
        match rx.await {
            Ok(Ok(v)) => Ok(v),
            Ok(Err(_)) | Err(_) => {
                Err(anyhow::anyhow!("{what} failed (the computation panicked)").into())
            }
        }
    }
}

/// Sets the flag when dropped: the request's future is dropped when the client goes away or
/// the timeout fires.
struct CancelOnDrop(Arc<AtomicBool>);

impl Drop for CancelOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}
