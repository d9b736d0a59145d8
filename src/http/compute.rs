//! The API's synchronous computations (target correction, validation, exports, reports, CSV
//! parsing): a pool of low-priority threads behind a semaphore, so they never starve the HTTP
//! side and never pile up. A request that finds every slot busy gets 503 with `Retry-After`; a
//! computation is told to stop (its cancel flag) as soon as its request ends, whether the
//! client went away or the request timeout answered 408.
//!
//! The slots are shared fairly: one account holds at most half of them (rounded up), and
//! viewers together at most all but one, so readers can never take the slot an operator's
//! upload needs. A server without accounts has one user, who may use every slot.

use super::error::{ApiError, ApiResult, RETRY_AFTER_SECS};
use crate::accounts::{Identity, Role};
use std::collections::HashMap;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use tokio::sync::{OwnedSemaphorePermit, Semaphore, oneshot};

pub struct Compute {
    slots: Arc<Semaphore>,
    capacity: usize,
    shares: Arc<Mutex<Shares>>,
    pool: Option<rayon::ThreadPool>,
}

/// Slots held now, by account and by all viewers.
#[derive(Default)]
struct Shares {
    by_user: HashMap<String, usize>,
    viewers: usize,
}

/// One held slot: its permit and its place in the shares, both given back when dropped.
struct Slot {
    _permit: OwnedSemaphorePermit,
    shares: Arc<Mutex<Shares>>,
    user: Option<String>,
    viewer: bool,
}

impl Drop for Slot {
    fn drop(&mut self) {
        let mut s = self.shares.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(u) = &self.user
            && let Some(n) = s.by_user.get_mut(u)
        {
            *n -= 1;
            if *n == 0 {
                s.by_user.remove(u);
            }
        }
        if self.viewer {
            s.viewers -= 1;
        }
    }
}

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
            shares: Arc::default(),
            pool,
        }
    }

    /// Most slots one account may hold at once.
    pub fn per_user(&self) -> usize {
        self.capacity.div_ceil(2)
    }

    /// Most slots all viewers together may hold: one is always left for those who write.
    pub fn for_viewers(&self) -> usize {
        (self.capacity - 1).max(1)
    }

    /// A slot for `who`, or 503 when every slot, the caller's share or the viewers' share is
    /// taken.
    fn acquire(&self, who: &Identity) -> ApiResult<Slot> {
        let user = match who {
            Identity::User { name, .. } => Some(name.to_ascii_lowercase()),
            Identity::Open | Identity::Bootstrap => None,
        };
        let viewer = who.role() == Role::Viewer;
        let mut s = self.shares.lock().unwrap_or_else(PoisonError::into_inner);
        let retry = format!("retry in {RETRY_AFTER_SECS} s");
        if let Some(u) = &user
            && s.by_user.get(u).copied().unwrap_or(0) >= self.per_user()
        {
            return Err(ApiError::Busy(format!(
                "you already run {} computations, your share of the server's {}; {retry}",
                self.per_user(),
                self.capacity
            )));
        }
        if viewer && s.viewers >= self.for_viewers() {
            return Err(ApiError::Busy(format!(
                "viewers already run {} computations, their share of the server's {}; {retry}",
                self.for_viewers(),
                self.capacity
            )));
        }
        let permit = self.slots.clone().try_acquire_owned().map_err(|_| {
            ApiError::Busy(format!(
                "the server is busy with {} other computations; {retry}",
                self.capacity
            ))
        })?;
        if let Some(u) = &user {
            *s.by_user.entry(u.clone()).or_default() += 1;
        }
        s.viewers += usize::from(viewer);
        Ok(Slot {
            _permit: permit,
            shares: self.shares.clone(),
            user,
            viewer,
        })
    }

    /// Computations running now.
    pub fn running(&self) -> usize {
        self.capacity - self.slots.available_permits()
    }

    /// Like [`Compute::run`], but waits up to `patience` for a slot instead of answering 503
    /// at once: for work that is part of accepting a request (a job submission's checks), not
    /// a computation the caller asked for.
    pub async fn run_waiting<T, F>(
        &self,
        who: &Identity,
        what: &str,
        patience: std::time::Duration,
        work: F,
    ) -> ApiResult<T>
    where
        T: Send + 'static,
        F: FnOnce(&AtomicBool) -> T + Send + 'static,
    {
        let deadline = tokio::time::Instant::now() + patience;
        let mut pause = std::time::Duration::from_millis(1);
        let slot = loop {
            match self.acquire(who) {
                Ok(slot) => break slot,
                Err(e) if tokio::time::Instant::now() + pause > deadline => return Err(e),
                Err(_) => {
                    tokio::time::sleep(pause).await;
                    pause = (pause * 2).min(std::time::Duration::from_millis(20));
                }
            }
        };
        self.spawn(slot, what, work).await
    }

    /// Runs `work` for `who` with a cancel flag that is set once this future is dropped (the
    /// request ended); the slot is held until `work` returns, so a stopped computation frees
    /// it only when it has really stopped.
    pub async fn run<T, F>(&self, who: &Identity, what: &str, work: F) -> ApiResult<T>
    where
        T: Send + 'static,
        F: FnOnce(&AtomicBool) -> T + Send + 'static,
    {
        let slot = self.acquire(who)?;
        self.spawn(slot, what, work).await
    }

    /// Runs `work` on the pool while `slot` is held.
    async fn spawn<T, F>(&self, slot: Slot, what: &str, work: F) -> ApiResult<T>
    where
        T: Send + 'static,
        F: FnOnce(&AtomicBool) -> T + Send + 'static,
    {
        let cancel = Arc::new(AtomicBool::new(false));
        let _guard = CancelOnDrop(cancel.clone());
        let (tx, rx) = oneshot::channel();
        let job = move || {
            let out = std::panic::catch_unwind(AssertUnwindSafe(|| work(&cancel)));
            drop(slot);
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

#[cfg(test)]
mod tests {
    use super::*;

    fn user(name: &str, role: Role) -> Identity {
        Identity::User {
            name: name.to_owned(),
            role,
        }
    }

    #[test]
    fn viewers_leave_a_slot_to_operators_and_no_account_takes_more_than_half() {
        let c = Compute::new(2);
        let v1 = c
            .acquire(&user("v1", Role::Viewer))
            .expect("a first viewer runs");
        // Another viewer finds the viewers' share taken, though a slot is free.
        let e = c.acquire(&user("v2", Role::Viewer)).err().expect("refused");
        assert!(e.to_string().contains("viewers already run 1"), "{e}");
        let op = c
            .acquire(&user("op", Role::Operator))
            .expect("the operator's slot");
        drop(v1);
        // One account holds at most half of the slots, whatever its role.
        let e = c
            .acquire(&user("OP", Role::Operator))
            .err()
            .expect("refused");
        assert!(e.to_string().contains("your share"), "{e}");
        let v2 = c
            .acquire(&user("v2", Role::Viewer))
            .expect("the freed slot");
        drop((op, v2));
        assert_eq!(c.shares.lock().unwrap().by_user.len(), 0);
        assert_eq!(c.shares.lock().unwrap().viewers, 0);
    }

    #[test]
    fn without_accounts_one_caller_may_use_every_slot() {
        let c = Compute::new(3);
        let held: Vec<Slot> = (0..3)
            .map(|_| c.acquire(&Identity::Open).unwrap())
            .collect();
        let e = c.acquire(&Identity::Open).err().expect("all taken");
        assert!(e.to_string().contains("busy with 3"), "{e}");
        drop(held);
        assert!(c.acquire(&Identity::Bootstrap).is_ok());
    }
}
