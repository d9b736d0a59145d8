//! The job queue's worker: claim, run on `spawn_blocking`, heartbeat, persist, recover.

mod audit;
mod job;

use crate::config::ServeArgs;
use crate::db;
use rand::Rng;
use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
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
    /// Jobs this process holds, from claim until their outcome is written (or given up): the
    /// sweep never recovers them, even when a full disk kept their heartbeats from landing.
    held: Mutex<HashSet<i64>>,
}

/// Results (and other outcomes) computed but not yet written: their final write is being
/// retried, e.g. while the disk is full. `/healthz` reports it.
static UNSAVED: AtomicUsize = AtomicUsize::new(0);

/// How many finished runs of this process wait for their outcome to be written.
pub fn unsaved() -> usize {
    UNSAVED.load(Ordering::Acquire)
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

    fn held(&self) -> std::sync::MutexGuard<'_, HashSet<i64>> {
        self.held.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[derive(Clone)]
struct Ctx {
    pool: crate::db::Db,
    queue: Arc<Queue>,
    owner: Arc<str>,
    lease: Duration,
    max_attempts: i64,
    /// `--keep-days`: finished jobs older than this are deleted.
    keep: Option<Duration>,
    stop: watch::Receiver<bool>,
    /// `--max-job-secs`.
    time_limit: Option<Duration>,
    /// `--audit-keep-days`: older audit entries are archived.
    audit: Option<crate::config::AuditRetention>,
}

/// A running worker; `stop` ends it after in-flight jobs stop (they go back to the queue).
pub struct Worker {
    stop: watch::Sender<bool>,
    task: tokio::task::JoinHandle<()>,
    /// PostgreSQL: the LISTEN task (wake-ups and view invalidation; see `db::notify`).
    listener: Option<tokio::task::JoinHandle<()>>,
}

impl Worker {
    /// Recovers jobs whose lease expired (a dead process's), then starts claiming. Live leases
    /// of another process on the same database are left alone; a dead process's jobs come back
    /// once their lease ends (within `--lease-secs`).
    pub async fn start(
        pool: crate::db::Db,
        queue: Arc<Queue>,
        cfg: &ServeArgs,
    ) -> anyhow::Result<Self> {
        let owner: String = format!(
            "{}-{:08x}",
            std::process::id(),
            rand::thread_rng().r#gen::<u32>()
        );
        let (stop, stop_rx) = watch::channel(false);
        let ctx = Ctx {
            pool,
            queue,
            owner: owner.into(),
            lease: cfg.lease(),
            max_attempts: cfg.max_attempts.max(1),
            keep: cfg.keep(),
            stop: stop_rx.clone(),
            time_limit: cfg.job_time_limit(),
            audit: cfg.audit_retention()?,
        };
        init_compute_pool();
        // Every node listens, API-only ones too: their cached job views must see other nodes'
        // writes.
        let (wake, cancel) = (ctx.queue.clone(), ctx.queue.clone());
        let listener = db::notify::listen(
            &ctx.pool,
            db::notify::Handlers {
                wake: Box::new(move || wake.notify.notify_one()),
                cancel: Box::new(move |id| cancel.cancel_local(id)),
            },
        );
        // A failure here (a read-only or full database) is not fatal: the sweep tries again.
        sweep_expired(&ctx).await;
        let workers = cfg.worker_count();
        if workers == 0 {
            tracing::info!("no worker slots (--workers 0): this node runs no job");
        } else {
            tracing::info!(workers, lease_s = ctx.lease.as_secs_f64(), "worker started");
        }
        let task = tokio::spawn(dispatch(ctx, workers, stop_rx));
        Ok(Worker {
            stop,
            task,
            listener,
        })
    }

    pub async fn stop(self) {
        let _ = self.stop.send(true);
        let _ = self.task.await;
        if let Some(l) = self.listener {
            l.abort();
        }
    }
}

/// Claims jobs while slots are free. A `solo` job (one that died beside others) is claimed only
/// when nothing else runs here, and nothing is claimed beside it until it ends.
async fn dispatch(ctx: Ctx, workers: usize, mut stop: watch::Receiver<bool>) {
    let slots = Arc::new(Semaphore::new(workers));
    // Each task ends with whether its job ran solo.
    let mut jobs: JoinSet<bool> = JoinSet::new();
    let mut solo_running = false;
    let sweeper = tokio::spawn(sweep_loop(ctx.clone(), stop.clone()));
    loop {
        while let Some(done) = jobs.try_join_next() {
            if done.unwrap_or(false) {
                solo_running = false;
            }
        }
        if solo_running {
            tokio::select! {
                done = jobs.join_next() => {
                    if done.is_none_or(|d| d.unwrap_or(false)) {
                        solo_running = false;
                    }
                }
                _ = stop.changed() => break,
            }
            continue;
        }
        let permit = tokio::select! {
            p = slots.clone().acquire_owned() => p.expect("semaphore never closed"),
            _ = stop.changed() => break,
        };
        let alone = jobs.is_empty();
        match db::jobs::claim(&ctx.pool, &ctx.owner, lease_until(ctx.lease), alone).await {
            Ok(Some(job)) => {
                let (ctx2, id, solo) = (ctx.clone(), job.id, job.solo);
                if solo {
                    tracing::info!(job = id, "job died beside others before; running it alone");
                }
                solo_running = solo;
                ctx.queue.held().insert(id);
                jobs.spawn(async move {
                    job::run(ctx2.clone(), job, permit).await;
                    ctx2.queue.held().remove(&id);
                    solo
                });
                continue;
            }
            Ok(None) => drop(permit),
            Err(e) => {
                drop(permit);
                let fault = db::fault(&e);
                tracing::error!(error = %e, ?fault, "claiming a job failed");
            }
        }
        // Idle, or the head of the queue waits to run alone: wake on a new job, a poll, or
        // one of ours ending.
        tokio::select! {
            _ = ctx.queue.notify.notified() => {}
            _ = tokio::time::sleep(idle_poll(&ctx.pool)) => {}
            Some(done) = jobs.join_next(), if !jobs.is_empty() => {
                if done.unwrap_or(false) {
                    solo_running = false;
                }
            }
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

/// How often an idle worker looks for jobs another process (or a sweep) queued. On SQLite that
/// poll is how jobs queued by another process are found. On PostgreSQL a NOTIFY wakes the
/// worker instead (`db::notify`), and the poll is only a backstop.
fn idle_poll(db: &db::Db) -> Duration {
    if db.dialect().notifies() {
        Duration::from_secs(10)
    } else {
        Duration::from_millis(500)
    }
}

async fn sweep_loop(ctx: Ctx, mut stop: watch::Receiver<bool>) {
    let mut tick = tokio::time::interval((ctx.lease / 2).max(Duration::from_millis(100)));
    let mut retention = ctx.keep.map(|keep| {
        // Often enough that a job outlives its retention by at most a twentieth of it.
        tokio::time::interval((keep / 20).clamp(Duration::from_millis(200), RETENTION_EVERY))
    });
    let mut audit = ctx
        .audit
        .is_some()
        .then(|| tokio::time::interval(audit::SWEEP_EVERY));
    loop {
        tokio::select! {
            _ = tick.tick() => sweep_expired(&ctx).await,
            _ = async { audit.as_mut().expect("guarded").tick().await },
                if audit.is_some() => audit::sweep(&ctx).await,
            _ = async { retention.as_mut().expect("guarded").tick().await },
                if retention.is_some() => sweep_retention(&ctx).await,
            _ = stop.changed() => break,
        }
    }
}

/// The longest pause between two retention sweeps.
const RETENTION_EVERY: Duration = Duration::from_secs(600);

async fn sweep_expired(ctx: &Ctx) {
    let held: Vec<i64> = ctx.queue.held().iter().copied().collect();
    match db::jobs::recover(&ctx.pool, db::now_ms(), ctx.max_attempts, &held).await {
        Ok(r) if r == db::jobs::Recovered::default() => {}
        Ok(r) => {
            tracing::warn!(
                requeued = r.requeued,
                failed = r.failed,
                "recovered expired leases"
            );
            ctx.queue.notify.notify_one();
        }
        Err(e) => {
            let fault = db::fault(&e);
            tracing::error!(error = %e, ?fault, "sweeping expired leases failed");
        }
    }
}

async fn sweep_retention(ctx: &Ctx) {
    let Some(keep) = ctx.keep else { return };
    match db::storage::delete_finished_before(&ctx.pool, keep).await {
        Ok(0) => {}
        Ok(n) => tracing::info!(jobs = n, "deleted finished jobs past --keep-days"),
        Err(e) => {
            let fault = db::fault(&e);
            tracing::error!(error = %e, ?fault, "the retention sweep failed");
        }
    }
}

/// Writes a run's outcome, retrying with backoff (100 ms doubling to 5 s) while the write fails,
/// e.g. on a full or read-only disk: the outcome stays in memory and the run keeps its lease
/// (extended between tries; the own sweep skips held jobs). It stops when the write lands, when
/// the claim turns out to have lost the job, or at shutdown after one last try; then the job is
/// still `running` under this lease and is recovered (and run again) once the lease expires.
async fn persist(ctx: &Ctx, id: i64, claim: i64, outcome: db::jobs::Outcome<'_>, label: &str) {
    let mut wait = Duration::from_millis(100);
    let mut counted = false;
    let mut stop = ctx.stop.clone();
    loop {
        let last = *stop.borrow();
        match db::jobs::finish(&ctx.pool, id, claim, outcome).await {
            Ok(true) => {
                tracing::info!(job = id, claim, outcome = label, "job ended");
                break;
            }
            Ok(false) => {
                tracing::warn!(job = id, claim, "lease lost; outcome discarded");
                break;
            }
            Err(e) if last => {
                tracing::error!(job = id, claim, error = %e,
                    "recording the outcome failed at shutdown; the job runs again after its lease");
                break;
            }
            Err(e) => {
                db::fault(&e);
                if !counted {
                    counted = true;
                    UNSAVED.fetch_add(1, Ordering::AcqRel);
                }
                tracing::warn!(job = id, claim, error = %e, retry_ms = wait.as_millis() as u64,
                    "recording the outcome failed; keeping it and retrying");
            }
        }
        tokio::select! {
            _ = tokio::time::sleep(wait) => {}
            _ = stop.changed() => {}
        }
        wait = (wait * 2).min(Duration::from_secs(5));
        if let Ok(false) =
            db::jobs::extend_lease(&ctx.pool, id, claim, lease_until(ctx.lease)).await
        {
            tracing::warn!(
                job = id,
                claim,
                "lease lost while retrying; outcome discarded"
            );
            break;
        }
    }
    if counted {
        UNSAVED.fetch_sub(1, Ordering::AcqRel);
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
/// once; on one shared pool a second Stage 1 job waited for the first to run out of work. A
/// pool is used by one job at a time and kept for the next (`IDLE_POOLS`), so a job does not
/// start and stop threads of its own.
fn job_pool() -> Result<rayon::ThreadPool, rayon::ThreadPoolBuildError> {
    if let Some(pool) = idle_pools().pop() {
        return Ok(pool);
    }
    let n = POOLS_BUILT.fetch_add(1, Ordering::Relaxed);
    rayon::ThreadPoolBuilder::new()
        .thread_name(move |i| format!("kincal-jobs{n}-{i}"))
        .start_handler(|_| lower_compute_priority())
        .build()
}

/// Gives a job's pool back for the next job (beyond `MAX_IDLE_POOLS` it is dropped).
fn return_pool(pool: rayon::ThreadPool) {
    let mut idle = idle_pools();
    if idle.len() < MAX_IDLE_POOLS {
        idle.push(pool);
    }
}

/// Job pools kept while no job uses them.
static IDLE_POOLS: Mutex<Vec<rayon::ThreadPool>> = Mutex::new(Vec::new());
static POOLS_BUILT: AtomicUsize = AtomicUsize::new(0);
const MAX_IDLE_POOLS: usize = 16;

fn idle_pools() -> std::sync::MutexGuard<'static, Vec<rayon::ThreadPool>> {
    IDLE_POOLS.lock().unwrap_or_else(|e| e.into_inner())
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
