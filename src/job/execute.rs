//! `execute`: runs a prepared job's Stage 1 or Stage 2 and builds its result document.

use super::prepare::{Prepared, limit_warnings};
use super::spec::Stage;
use super::{RunError, invalid};
use crate::calib::auto::{self, AutoChoice, AutoSpec};
use crate::calib::cost::{self};
use crate::calib::outliers;
use crate::calib::solve::{Control, Settings};
use crate::calib::stage1::{self};
use crate::calib::stage2::{self, CalibError, Stage2Input};
pub use crate::docs::build::TargetStart;
use crate::docs::{ResultDoc, Stage2Doc};
use crate::job::screen;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// One Stage 2 fit (or two, with `drop_outliers`): the document with the outlier screen and
/// the validation.
fn identify(
    job: &Prepared,
    input: &Stage2Input<'_>,
    control: Control<'_>,
) -> Result<Stage2Doc, RunError> {
    let res = stage2::calibrate(input, control)?;
    checkpoint(control)?;
    let mut doc = crate::docs::build::stage2_doc(&job.context(), &res);
    let scr = screen::screen_fit(input.meas, &res);
    checkpoint(control)?;
    let suspects = scr.as_ref().map_or(&[][..], |s| &s.suspects[..]);
    let validate = |doc: &mut Stage2Doc| -> Result<(), RunError> {
        if let Some(v) = &job.validation {
            checkpoint(control)?;
            doc.validation = Some(crate::job::post::validate(doc, &job.robot, v)?);
            checkpoint(control)?;
        }
        Ok(())
    };
    if job.drop_outliers
        && let Some(s) = scr.as_ref().filter(|_| !suspects.is_empty())
    {
        let keep = outliers::kept_rows(input.meas.points(), suspects);
        let sub = input.meas.subset(&keep);
        let res2 = stage2::calibrate(
            &Stage2Input {
                meas: &sub,
                ..input.clone()
            },
            control,
        )
        .map_err(|e| match e {
            CalibError::Refused(_) => invalid(format!(
                "after dropping {} suspected outliers: {e}",
                suspects.len()
            )),
            e => e.into(),
        })?;
        checkpoint(control)?;
        let mut refit = crate::docs::build::stage2_doc(&job.context(), &res2);
        refit.points = keep.len();
        validate(&mut doc)?;
        validate(&mut refit)?;
        let mut info = screen::screen_doc(Some(s));
        info.first_fit = Some(screen::first_fit(&doc, &refit));
        refit.outlier_screen = Some(info);
        refit.outliers = screen::outlier_rows(&job.dataset, Some(s));
        refit.dropped_lines = screen::lines(&job.dataset, s);
        refit.drop_outliers = true;
        return Ok(refit);
    }
    validate(&mut doc)?;
    doc.outlier_screen = Some(screen::screen_doc(scr.as_ref()));
    doc.outliers = screen::outlier_rows(&job.dataset, scr.as_ref());
    doc.drop_outliers = job.drop_outliers;
    Ok(doc)
}

/// Runs a prepared job and renders its result as the CLI's `--json` output. A job with a time
/// limit stops once it is spent, wherever it is, and fails with "time limit".
pub fn execute(job: &Prepared, progress: Progress<'_>) -> Result<ResultDoc, RunError> {
    let deadline = job.time_limit.map(|d| Instant::now() + d);
    execute_until(job, progress, deadline).map_err(|e| match e {
        RunError::TimeLimit(_) => RunError::TimeLimit(format!(
            "time limit: the job ran longer than {} s (--max-job-secs) and was stopped; estimated cost {}",
            job.time_limit.map_or(0.0, |d| d.as_secs_f64()),
            cost::estimate(&job.cost_spec()).describe()
        )),
        e => e,
    })
}

fn execute_until(
    job: &Prepared,
    progress: Progress<'_>,
    deadline: Option<Instant>,
) -> Result<ResultDoc, RunError> {
    // Under a watch, every pass over the data sees a cancel or the deadline within a block of
    // rows; whatever a stopped pass made fail is reported as the stop.
    Control::new(progress.cancel, deadline).watch(|control| {
        execute_watched(job, progress, deadline, control).or_else(|e| {
            checkpoint(control)?;
            Err(e)
        })
    })
}

fn execute_watched(
    job: &Prepared,
    progress: Progress<'_>,
    deadline: Option<Instant>,
    control: Control<'_>,
) -> Result<ResultDoc, RunError> {
    let meas = job.dataset.measurements();
    let out = match job.stage {
        Stage::Identify => {
            let choice: Option<AutoChoice> = if job.auto {
                let spec = AutoSpec {
                    seed: job.assess.seed,
                    solver: job.solver,
                    ..AutoSpec::default()
                };
                // The choice takes most of an auto job: its share of the progress is 0.9.
                let share = |p: f64| {
                    if let Some(f) = progress.on_progress {
                        f(0.9 * p);
                    }
                };
                let chosen =
                    auto::choose(&job.robot, &meas, &job.bounds, &spec, control, Some(&share));
                checkpoint(control)?;
                let c = chosen?;
                if let Some(f) = progress.on_progress {
                    f(0.9);
                }
                Some(c)
            } else {
                None
            };
            let selection = choice.as_ref().map_or(&job.selection, |c| c.selection());
            let bounds = choice.as_ref().map_or(&job.bounds, |c| &c.bounds);
            let input = Stage2Input {
                robot: &job.robot,
                meas: &meas,
                selection,
                bounds,
                solver: job.solver,
                settings: Settings::default(),
                objective: job.objective,
                relax_points_rule: job.auto,
            };
            let mut doc = identify(job, &input, control)?;
            if let Some(c) = &choice {
                doc.model = Some("auto".into());
                doc.auto = Some(crate::docs::build::auto_doc(c));
            }
            ResultDoc::Identify(Box::new(doc))
        }
        Stage::Assess => {
            let cb = |done: usize, total: usize| {
                if let Some(f) = progress.on_progress {
                    f(done as f64 / total.max(1) as f64);
                }
            };
            let ctl = stage1::AssessControl {
                cancel: progress.cancel,
                progress: Some(&cb),
            };
            let res = stage1::assess_until(
                &job.robot,
                &meas,
                &job.selection,
                &job.bounds,
                &job.assess,
                ctl,
                deadline,
            )?;
            if res.cancelled {
                return Err(RunError::Cancelled);
            }
            ResultDoc::Assess(Box::new(crate::docs::build::stage1_doc(
                &job.context(),
                &res,
            )))
        }
    };
    let mut out = out;
    let mut warnings = limit_warnings(&job.robot, &job.dataset, "calibration data");
    if let Some(v) = &job.validation {
        warnings.extend(limit_warnings(&job.robot, v, "validation data"));
    }
    *out.warnings_mut() = warnings;
    if let Some(f) = progress.on_progress {
        f(1.0);
    }
    Ok(out)
}

/// `Err` once the job is cancelled or past its deadline.
fn checkpoint(control: Control<'_>) -> Result<(), RunError> {
    Ok(stage2::checkpoint(control)?)
}

/// Hooks for a running job: a cancel flag and a progress callback (0..1).
#[derive(Default, Clone, Copy)]
pub struct Progress<'a> {
    pub cancel: Option<&'a AtomicBool>,
    pub on_progress: Option<&'a (dyn Fn(f64) + Sync)>,
}
