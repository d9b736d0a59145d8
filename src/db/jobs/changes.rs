//! Which jobs this process has written, so that a cached view or a waiting poll learns of a
//! change to its own job without being disturbed by every other job's.
//!
//! A write to job `id` bumps the counter of stripe `id mod STRIPES` and wakes that stripe's
//! waiters. A write whose job is not known (a retention sweep, another process's change heard
//! on PostgreSQL, a gap in listening) bumps the one counter every version includes and wakes
//! everyone. Two jobs that share a stripe see each other's writes: a spurious wake-up or a
//! view read again, never a change missed. Each counter is bumped once the write has
//! returned, committed or not, so a version read before a read of the row is known to be stale
//! after any write that follows it.

use std::sync::LazyLock;
use std::sync::atomic::{AtomicU64, Ordering};
use tokio::sync::Notify;
use tokio::sync::futures::Notified;

/// Stripes of row ids; a power of two well above the number of jobs polled at once.
const STRIPES: usize = 1024;

struct Stripe {
    writes: AtomicU64,
    changed: Notify,
}

static STRIPE: LazyLock<Vec<Stripe>> = LazyLock::new(|| {
    (0..STRIPES)
        .map(|_| Stripe {
            writes: AtomicU64::new(0),
            changed: Notify::new(),
        })
        .collect()
});

/// Writes of no known job: they count towards every job's version and wake every waiter.
static EVERY: AtomicU64 = AtomicU64::new(0);
static ANY: LazyLock<Notify> = LazyLock::new(Notify::new);
/// Every job write of this process, known job or not.
static TOTAL: AtomicU64 = AtomicU64::new(0);

fn stripe(id: i64) -> &'static Stripe {
    &STRIPE[id.rem_euclid(STRIPES as i64) as usize]
}

/// What job `id` looked like to this process's writes: equal versions read at two instants
/// mean no write of this process that could touch the job finished in between.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Version {
    every: u64,
    stripe: u64,
}

impl Version {
    /// A version with these counts (for tests of what keys on versions).
    #[cfg(test)]
    pub(crate) fn at(every: u64, stripe: u64) -> Self {
        Version { every, stripe }
    }
}

/// Job `id`'s version now.
pub fn version(id: i64) -> Version {
    Version {
        every: EVERY.load(Ordering::Acquire),
        stripe: stripe(id).writes.load(Ordering::Acquire),
    }
}

/// The number of job writes this process has finished so far.
pub fn writes() -> u64 {
    TOTAL.load(Ordering::Acquire)
}

/// Records a write that may have changed any job.
pub(crate) fn wrote<T>(outcome: T) -> T {
    EVERY.fetch_add(1, Ordering::AcqRel);
    TOTAL.fetch_add(1, Ordering::AcqRel);
    ANY.notify_waiters();
    outcome
}

/// Records a write to job `id` (its row id).
pub(crate) fn wrote_job<T>(id: i64, outcome: T) -> T {
    let s = stripe(id);
    s.writes.fetch_add(1, Ordering::AcqRel);
    TOTAL.fetch_add(1, Ordering::AcqRel);
    s.changed.notify_waiters();
    outcome
}

/// The futures that are ready after the next write that may touch job `id`: its own stripe's
/// and the writes of no known job. Pin both and `enable` them before reading the state they
/// wait for, so that no write in between is missed; either being ready means "read again".
pub fn next_write(id: i64) -> [Notified<'static>; 2] {
    [stripe(id).changed.notified(), ANY.notified()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_write_changes_its_own_jobs_version_and_an_unknown_one_every_version() {
        // Stripes no other test's jobs use (their row ids are small).
        let (a, b) = (1007, 1008);
        let (va, vb) = (version(a), version(b));
        wrote_job(a, ());
        assert_ne!(version(a), va, "its own write");
        assert_eq!(version(b), vb, "another stripe's write");
        let (va, vb) = (version(a), version(b));
        wrote(());
        assert_ne!(version(a), va);
        assert_ne!(version(b), vb);
        let va = version(a);
        wrote_job(a + STRIPES as i64, ());
        assert_ne!(
            version(a),
            va,
            "a job of the same stripe: a spurious change, never a missed one"
        );
    }

    #[tokio::test]
    async fn a_waiter_wakes_at_its_own_jobs_write_and_not_at_another_stripes() {
        let [own, any] = next_write(1021);
        tokio::pin!(own, any);
        own.as_mut().enable();
        any.as_mut().enable();
        wrote_job(1022, ());
        let quiet = tokio::time::timeout(std::time::Duration::from_millis(20), &mut own);
        assert!(quiet.await.is_err(), "woken by another job's write");
        wrote(());
        tokio::time::timeout(std::time::Duration::from_secs(5), &mut any)
            .await
            .expect("woken by a write of no known job");
        wrote_job(1021, ());
        tokio::time::timeout(std::time::Duration::from_secs(5), &mut own)
            .await
            .expect("woken by its own job's write");
    }
}
