//! One attempt at one job: load inputs, run `prepare` + `execute` on the blocking pool, keep the
//! lease alive, write progress (throttled) and the outcome, all fenced on (id, claim).

use super::{Ctx, lease_until};
use crate::calib::robots::RobotSpec;
use crate::calib::solve::Control;
use crate::calib::{Error, Stop};
use crate::dataset::Source;
use crate::db::{self, jobs::JobKind, jobs::Outcome};
use crate::job::RunError;
use crate::job::execute::execute;
use crate::job::invalid;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;
use tokio::sync::OwnedSemaphorePermit;

/// Progress is written at most this often.
const PROGRESS_EVERY: Duration = Duration::from_millis(200);

enum Ended {
    Done(String),
    Failed(String),
    Stopped,
}

pub(super) async fn run(ctx: Ctx, job: db::jobs::Claimed, slot: OwnedSemaphorePermit) {
    // `attempt` below is this claim's fencing token (`claims`), not the job's attempt count.
    let (id, attempt) = (job.id, job.claim);
    tracing::info!(job = id, uid = %job.uid, attempt, "job started");
    let cancel = Arc::new(AtomicBool::new(job.cancel_requested));
    ctx.queue.lock().insert(id, cancel.clone());
    let progress = Arc::new(AtomicU64::new(0f64.to_bits()));
    let beat = tokio::spawn(heartbeat(
        ctx.clone(),
        id,
        attempt,
        cancel.clone(),
        progress.clone(),
    ));

    let limit = ctx.time_limit;
    let ended = match job.kind {
        JobKind::Plan => {
            let (request, robot) = (job.request.clone(), job.robot.clone());
            plan(id, request, robot, cancel, progress, limit).await
        }
        JobKind::Calibrate => match load_inputs(&ctx, &job).await {
            Ok(inputs) => solve(id, job.request.clone(), inputs, cancel, progress, limit).await,
            Err(e) => Ended::Failed(e.to_string()),
        },
    };
    beat.abort();
    ctx.queue.lock().remove(&id);
    // The computation is over: its slot may run the next job while this one's outcome is
    // written (a durable write waits for the disk, not for a core). The job stays held
    // (`Queue::held`) until `persist` returns, so no sweep takes it meanwhile.
    drop(slot);

    let (outcome, label) = match &ended {
        Ended::Done(result) => (Outcome::Succeeded(result), "succeeded"),
        Ended::Failed(msg) => (Outcome::Failed(msg), "failed"),
        Ended::Stopped => (Outcome::Stopped, "stopped"),
    };
    super::persist(&ctx, id, attempt, outcome, label).await;
}

struct Inputs {
    csv: Source,
    validation_csv: Option<Source>,
    robot: RobotSpec,
}

/// Why a claimed job's inputs could not be loaded (the job then fails with this message).
#[derive(Debug, thiserror::Error)]
enum LoadError {
    #[error("reading the dataset: {0}")]
    Read(#[from] sqlx::Error),
    #[error("the dataset no longer exists")]
    DatasetGone,
    #[error("this calibration job names no dataset")]
    NoDataset,
    #[error("stored robot is unreadable: {0}")]
    Robot(#[from] serde_json::Error),
}

async fn load_csv(ctx: &Ctx, id: i64) -> Result<Source, LoadError> {
    db::datasets::source(&ctx.pool, id)
        .await?
        .ok_or(LoadError::DatasetGone)
}

async fn load_inputs(ctx: &Ctx, job: &db::jobs::Claimed) -> Result<Inputs, LoadError> {
    let dataset = job.dataset_id.ok_or(LoadError::NoDataset)?;
    let csv = load_csv(ctx, dataset).await?;
    let validation_csv = match job.validation_dataset_id {
        Some(id) => Some(load_csv(ctx, id).await?),
        None => None,
    };
    let robot: RobotSpec = serde_json::from_str(&job.robot)?;
    Ok(Inputs {
        csv,
        validation_csv,
        robot,
    })
}

async fn solve(
    job: i64,
    request: String,
    inputs: Inputs,
    cancel: Arc<AtomicBool>,
    progress: Arc<AtomicU64>,
    time_limit: Option<Duration>,
) -> Ended {
    let work = move || -> Result<crate::docs::ResultDoc, RunError> {
        let req: crate::job::request::JobRequest = serde_json::from_str(&request)
            .map_err(|e| invalid(format!("the stored request: {e}")))?;
        let robot = inputs
            .robot
            .to_robot()
            .map_err(|e| invalid(e.to_string()))?;
        let validation = inputs.validation_csv.as_ref();
        // The time limit runs from here: past it the solve stops wherever it is (the same
        // checks as a cancel) and the job fails with "time limit", freeing this worker.
        let prepare = || {
            crate::job::prepare::prepare_job(&req.spec, robot, &inputs.csv, validation)
                .map(|p| p.with_time_limit(time_limit))
        };
        let report = |p: f64| progress.store(p.clamp(0.0, 1.0).to_bits(), Ordering::Relaxed);
        let run = |prepared: &crate::job::prepare::Prepared| {
            execute(
                prepared,
                Control::new(Some(&cancel), None).with_progress(&report),
            )
        };
        // A quick job (small inputs, a small estimate) runs here at normal priority, any other
        // on the job's own low-priority pool (see `QUICK_JOB_CORE_SECONDS`).
        if !crate::job::prepare::quick_to_parse(&inputs.csv, validation) {
            return on_compute_pool(job, || run(&prepare()?));
        }
        let prepared = prepare()?;
        if prepared.is_quick() {
            return run(&prepared);
        }
        on_compute_pool(job, || run(&prepared))
    };
    // A slow solve runs on the job's own low-priority pool; this blocking-pool thread only
    // waits. A panic is carried back and re-raised here, where the JoinError below turns it
    // into a failed job.
    let task = tokio::task::spawn_blocking(work);
    match task.await {
        Ok(Ok(value)) => match serde_json::to_string(&value) {
            Ok(s) => Ended::Done(s),
            Err(e) => Ended::Failed(format!("the result could not be serialised: {e}")),
        },
        Ok(Err(RunError::Calib(Error::Stopped(Stop::Cancelled)))) => Ended::Stopped,
        Ok(Err(e)) => Ended::Failed(e.to_string()),
        Err(e) => Ended::Failed(panic_message(e)),
    }
}

/// A plan job: `POST /api/plans` too large to answer at once. It stops on a cancel (handed back
/// or cancelled, as a calibration) and at the time limit (failed, saying so).
async fn plan(
    job: i64,
    request: String,
    robot: String,
    cancel: Arc<AtomicBool>,
    progress: Arc<AtomicU64>,
    time_limit: Option<Duration>,
) -> Ended {
    let work = move || -> Ended {
        let req: crate::job::plan::PlanRequest = match serde_json::from_str(&request) {
            Ok(r) => r,
            Err(e) => return Ended::Failed(format!("the stored plan request: {e}")),
        };
        let robot = match serde_json::from_str::<RobotSpec>(&robot)
            .map_err(|e| format!("stored robot is unreadable: {e}"))
            .and_then(|s| s.to_robot().map_err(|e| e.to_string()))
        {
            Ok(r) => r,
            Err(e) => return Ended::Failed(e),
        };
        let prepared = match crate::job::plan::prepare(&req, &robot) {
            Ok(p) => p,
            Err(e) => return Ended::Failed(e.to_string()),
        };
        let deadline = time_limit.map(|t| std::time::Instant::now() + t);
        let report = |p: f64| progress.store(p.clamp(0.0, 1.0).to_bits(), Ordering::Relaxed);
        let control = Control::new(Some(&cancel), deadline).with_progress(&report);
        match crate::job::plan::execute(&prepared, &robot, control) {
            Ok(doc) => match serde_json::to_string(&crate::docs::plan::PlanResponse::new(doc)) {
                Ok(s) => Ended::Done(s),
                Err(e) => Ended::Failed(format!("the plan could not be serialised: {e}")),
            },
            Err(Error::Stopped(Stop::Cancelled)) => Ended::Stopped,
            Err(Error::Stopped(Stop::TimeLimit)) => Ended::Failed(format!(
                "time limit: the plan ran longer than {} s (--max-job-secs) and was stopped; plan fewer points or candidates",
                time_limit.map_or(0.0, |d| d.as_secs_f64())
            )),
            Err(e) => Ended::Failed(e.to_string()),
        }
    };
    let task = tokio::task::spawn_blocking(move || on_compute_pool(job, work));
    task.await
        .unwrap_or_else(|e| Ended::Failed(panic_message(e)))
}

/// Runs `work` on a pool of its own (see `job_pool`) and waits for it; a panic there is re-raised
/// here (and the pool dropped). Where no pool can be built the work runs on this thread, its
/// parallel parts on the shared low-priority pool.
pub(crate) fn on_compute_pool<T: Send>(job: i64, work: impl FnOnce() -> T + Send) -> T {
    match super::job_pool() {
        Ok(pool) => {
            let out = pool.install(work);
            super::return_pool(pool);
            out
        }
        Err(e) => {
            tracing::warn!(job, error = %e, "no solver pool of its own; using the shared one");
            work()
        }
    }
}

fn panic_message(e: tokio::task::JoinError) -> String {
    if !e.is_panic() {
        return "the calibration task was aborted".into();
    }
    let p = e.into_panic();
    let msg = p
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| p.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "no message".into());
    format!("internal error: the calibration panicked ({msg}); please report it with the request")
}

/// Every 200 ms writes changed progress; every third of the lease extends the lease and reads
/// the cancel flag (a cancel from another process, or a lost lease, stops the solve).
async fn heartbeat(
    ctx: Ctx,
    id: i64,
    attempt: i64,
    cancel: Arc<AtomicBool>,
    progress: Arc<AtomicU64>,
) {
    let beat_every = (ctx.lease / 3).max(PROGRESS_EVERY);
    let mut tick = tokio::time::interval(PROGRESS_EVERY);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    // A cancel requested between the claim and the registration of this job's local flag
    // (which `cancel_local` then missed) is read from the database at once, not a lease third
    // later; a read, so a short job costs no write for it.
    match db::jobs::cancel_requested(&ctx.pool, id, attempt).await {
        Ok(Some(false)) => {}
        Ok(Some(true)) | Ok(None) => cancel.store(true, Ordering::Relaxed),
        Err(e) => tracing::warn!(job = id, error = %e, "reading the cancel flag failed"),
    }
    let mut last_beat = tokio::time::Instant::now();
    let mut written = 0f64.to_bits();
    loop {
        tick.tick().await;
        let p = progress.load(Ordering::Relaxed);
        if last_beat.elapsed() >= beat_every {
            last_beat = tokio::time::Instant::now();
            written = p;
            let lease = lease_until(ctx.lease);
            match db::jobs::heartbeat(&ctx.pool, id, attempt, lease, f64::from_bits(p)).await {
                Ok(Some(false)) => {}
                Ok(Some(true)) | Ok(None) => cancel.store(true, Ordering::Relaxed),
                Err(e) => tracing::warn!(job = id, error = %e, "heartbeat failed"),
            }
        } else if p != written {
            written = p;
            if let Err(e) = db::jobs::set_progress(&ctx.pool, id, attempt, f64::from_bits(p)).await
            {
                tracing::warn!(job = id, error = %e, "writing progress failed");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{on_compute_pool, panic_message};

    #[tokio::test]
    async fn a_panic_on_the_compute_pool_becomes_a_failed_job_message() {
        let ok = tokio::task::spawn_blocking(|| on_compute_pool(1, || 41 + 1))
            .await
            .unwrap();
        assert_eq!(ok, 42);
        let err = tokio::task::spawn_blocking(|| {
            on_compute_pool(2, || -> i32 { panic!("solver blew up") })
        })
        .await
        .unwrap_err();
        assert!(panic_message(err).contains("solver blew up"));
    }
}
