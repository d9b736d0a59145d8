//! The job queue's worker: claim, run on `spawn_blocking`, heartbeat, persist, recover.

mod job;
pub mod request;

use crate::config::ServeArgs;
use crate::db;
use rand::Rng;
use sqlx::SqlitePool;
use std::collections::HashMap;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{Notify, Semaphore, watch};
use tokio::task::JoinSet;

/// What the HTTP side shares with the worker: a wake-up for new jobs and the cancel flags of
/// the jobs this process runs.
#[derive(Default)]
pub struct Queue {
    pub notify: Notify,
    running: Mutex<HashMap<i64, Arc<AtomicBool>>>,
}

impl Queue {
    /// Flips the in-memory cancel flag of a job running here, if any.
    pub fn cancel_local(&self, id: i64) {
        if let Some(flag) = self.lock().get(&id) {
            flag.store(true, std::sync::atomic::Ordering::Relaxed);
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<i64, Arc<AtomicBool>>> {
        self.running.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[derive(Clone)]
struct Ctx {
    pool: SqlitePool,
    queue: Arc<Queue>,
    owner: Arc<str>,
    lease: Duration,
    max_attempts: i64,
}

/// A running worker; `stop` ends it after in-flight jobs stop (they go back to the queue).
pub struct Worker {
    stop: watch::Sender<bool>,
    task: tokio::task::JoinHandle<()>,
}

impl Worker {
    /// Re-queues jobs a dead process left running, then starts claiming.
    pub async fn start(
        pool: SqlitePool,
        queue: Arc<Queue>,
        cfg: &ServeArgs,
    ) -> anyhow::Result<Self> {
        let owner: String = format!(
            "{}-{:08x}",
            std::process::id(),
            rand::thread_rng().r#gen::<u32>()
        );
        let ctx = Ctx {
            pool,
            queue,
            owner: owner.into(),
            lease: cfg.lease(),
            max_attempts: cfg.max_attempts.max(1),
        };
        init_compute_pool();
        let n = db::jobs::recover(&ctx.pool, None, ctx.max_attempts).await?;
        if n > 0 {
            tracing::warn!(
                jobs = n,
                "recovered jobs left running by a previous process"
            );
        }
        let (stop, stop_rx) = watch::channel(false);
        let workers = cfg.worker_count();
        tracing::info!(workers, lease_s = ctx.lease.as_secs_f64(), "worker started");
        let task = tokio::spawn(dispatch(ctx, workers, stop_rx));
        Ok(Worker { stop, task })
    }

    pub async fn stop(self) {
        let _ = self.stop.send(true);
        let _ = self.task.await;
    }
}

async fn dispatch(ctx: Ctx, workers: usize, mut stop: watch::Receiver<bool>) {
    let slots = Arc::new(Semaphore::new(workers));
    let mut jobs = JoinSet::new();
    let sweeper = tokio::spawn(sweep_loop(ctx.clone(), stop.clone()));
    loop {
        while jobs.try_join_next().is_some() {}
        let permit = tokio::select! {
            p = slots.clone().acquire_owned() => p.expect("semaphore never closed"),
            _ = stop.changed() => break,
        };
        match db::jobs::claim(&ctx.pool, &ctx.owner, lease_until(ctx.lease)).await {
            Ok(Some(job)) => {
                jobs.spawn(job::run(ctx.clone(), job, permit));
                continue;
            }
            Ok(None) => drop(permit),
            Err(e) => {
                drop(permit);
                tracing::error!(error = %e, "claiming a job failed");
            }
        }
        tokio::select! {
            _ = ctx.queue.notify.notified() => {}
            _ = tokio::time::sleep(IDLE_POLL) => {}
            _ = stop.changed() => break,
        }
    }
    // Shutdown: ask running jobs to stop; `finish` hands them back to the queue.
    for flag in ctx.queue.lock().values() {
        flag.store(true, std::sync::atomic::Ordering::Relaxed);
    }
    while jobs.join_next().await.is_some() {}
    let _ = sweeper.await;
}

/// How often an idle worker looks for jobs another process (or a sweep) queued.
const IDLE_POLL: Duration = Duration::from_millis(500);

async fn sweep_loop(ctx: Ctx, mut stop: watch::Receiver<bool>) {
    let mut tick = tokio::time::interval((ctx.lease / 2).max(Duration::from_millis(100)));
    loop {
        tokio::select! {
            _ = tick.tick() => sweep_expired(&ctx).await,
            _ = stop.changed() => break,
        }
    }
}

async fn sweep_expired(ctx: &Ctx) {
    match db::jobs::recover(&ctx.pool, Some(db::now_ms()), ctx.max_attempts).await {
        Ok(0) => {}
        Ok(n) => tracing::warn!(jobs = n, "re-queued jobs whose lease expired"),
        Err(e) => tracing::error!(error = %e, "sweeping expired leases failed"),
    }
}

/// Solver threads run under `SCHED_IDLE` (falling back to nice 19 where that is refused): the
/// kernel preempts them at once whenever an HTTP or database thread wakes, so requests are
/// answered promptly while solves saturate the cores, and a solve still gets every cycle the
/// HTTP side leaves.
pub(crate) fn lower_compute_priority() {
    use thread_priority::{
        NormalThreadSchedulePolicy, ThreadPriority, ThreadSchedulePolicy,
        set_current_thread_priority, set_thread_priority_and_policy, thread_native_id,
    };
    let idle = ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Idle);
    if set_thread_priority_and_policy(thread_native_id(), ThreadPriority::Min, idle).is_ok() {
        return;
    }
    if let Err(e) = set_current_thread_priority(ThreadPriority::Min) {
        tracing::debug!(error = ?e, "could not lower the priority of a solver thread");
    }
}

/// The shared rayon pool, its threads at low priority, for the little parallel work done outside
/// a job (validating a submission, post-processing a result). Only the first call in a process
/// builds it (later ones, e.g. in tests, keep that pool).
fn init_compute_pool() {
    let _ = rayon::ThreadPoolBuilder::new()
        .thread_name(|i| format!("kincal-solve-{i}"))
        .start_handler(|_| lower_compute_priority())
        .build_global();
}

/// A job's own pool: one low-priority thread per core. Jobs running side by side then share the
/// cores through the kernel's scheduler, so each makes progress and each sees its cancel flag at
/// once; on one shared pool a second Stage 1 job waited for the first to run out of work.
fn job_pool(job: i64) -> Result<rayon::ThreadPool, rayon::ThreadPoolBuildError> {
    rayon::ThreadPoolBuilder::new()
        .thread_name(move |i| format!("kincal-job{job}-{i}"))
        .start_handler(|_| lower_compute_priority())
        .build()
}

fn lease_until(lease: Duration) -> i64 {
    db::now_ms() + lease.as_millis() as i64
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use thread_priority::{
        NormalThreadSchedulePolicy, ThreadSchedulePolicy, thread_schedule_policy,
    };

    #[test]
    fn solver_threads_run_under_sched_idle_and_leave_the_caller_alone() {
        let policy = std::thread::spawn(|| {
            super::lower_compute_priority();
            thread_schedule_policy().unwrap()
        })
        .join()
        .unwrap();
        let idle = ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Idle);
        assert_eq!(policy, idle);
        assert_ne!(thread_schedule_policy().unwrap(), idle);
    }
}
