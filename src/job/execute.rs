//! `execute`: runs a prepared job's Stage 1 or Stage 2 and builds its result document.

use super::prepare::{Prepared, limit_warnings};
use super::spec::Stage;
use super::{RunError, invalid};
use crate::calib::auto::{self, AutoChoice, AutoSpec};
use crate::calib::cost::{self};
use crate::calib::objective::Measurements;
use crate::calib::outliers;
use crate::calib::solve::{Control, Settings};
use crate::calib::stage1;
use crate::calib::stage2::{self, Stage2Input};
use crate::calib::{Error, Stop};
pub use crate::docs::build::TargetStart;
use crate::docs::{ResultDoc, Stage2Doc};
use crate::job::screen;
use std::time::Instant;

/// One Stage 2 fit (or two, with `drop_outliers`): the document with the outlier screen and
/// the validation.
fn identify(
    job: &Prepared,
    input: &Stage2Input<'_>,
    control: Control<'_>,
) -> Result<Stage2Doc, RunError> {
    let res = stage2::calibrate(input, control)?;
    control.checkpoint()?;
    let mut doc = crate::docs::build::stage2_doc(&job.context(), &res);
    let scr = screen::screen_fit(input.meas, &res);
    control.checkpoint()?;
    let suspects = scr.as_ref().map_or(&[][..], |s| &s.suspects[..]);
    let validate = |doc: &mut Stage2Doc| -> Result<(), RunError> {
        if let Some(v) = &job.validation {
            control.checkpoint()?;
            doc.validation = Some(crate::job::post::validate(doc, &job.file_robot, v)?);
            control.checkpoint()?;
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
            Error::Refused(_) => invalid(format!(
                "after dropping {} suspected outliers: {e}",
                suspects.len()
            )),
            e => e.into(),
        })?;
        control.checkpoint()?;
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

/// Runs a prepared job and renders its result as the CLI's `--json` output, telling `control`'s
/// progress the share done and stopping on its cancel. A job with a time limit stops once it is
/// spent, wherever it is, and fails with "time limit". Under a watch, every pass over the data
/// sees a cancel or the deadline within a block of rows; whatever a stopped pass made fail is
/// reported as the stop.
pub fn execute(job: &Prepared, control: Control<'_>) -> Result<ResultDoc, RunError> {
    let deadline = job.time_limit.map(|d| Instant::now() + d);
    control
        .until(deadline)
        .watch(|control| {
            run(job, control).or_else(|e| {
                control.checkpoint()?;
                Err(e)
            })
        })
        .map_err(|e| match e {
            RunError::Calib(Error::Stopped(Stop::TimeLimit)) => RunError::TimeLimit {
                secs: job.time_limit.map_or(0.0, |d| d.as_secs_f64()),
                cost: cost::estimate(&job.cost_spec()).describe(),
            },
            e => e,
        })
}

/// The job's stage, its document with the warnings about the data's joint limits.
fn run(job: &Prepared, control: Control<'_>) -> Result<ResultDoc, RunError> {
    let meas = job.dataset.measurements().with_noise(job.noise);
    let mut out = match job.stage {
        Stage::Identify => ResultDoc::Identify(Box::new(calibrate(job, &meas, control)?)),
        Stage::Assess => {
            let res = stage1::assess(
                &job.robot,
                &meas,
                &job.selection,
                &job.bounds,
                &job.assess,
                control,
            )?;
            if res.cancelled {
                return Err(Stop::Cancelled.into());
            }
            ResultDoc::Assess(Box::new(crate::docs::build::stage1_doc(
                &job.context(),
                &res,
            )))
        }
    };
    let mut warnings = limit_warnings(&job.robot, &job.dataset, "calibration data");
    if let Some(v) = &job.validation {
        warnings.extend(limit_warnings(&job.robot, v, "validation data"));
    }
    *out.warnings_mut() = warnings;
    control.report(1.0);
    Ok(out)
}

/// Stage 2 with the job's parameters, or with those `--model auto` chooses.
fn calibrate(
    job: &Prepared,
    meas: &Measurements,
    control: Control<'_>,
) -> Result<Stage2Doc, RunError> {
    let choice = choose(job, meas, control)?;
    let selection = choice.as_ref().map_or(&job.selection, |c| c.selection());
    let bounds = choice.as_ref().map_or(&job.bounds, |c| &c.bounds);
    let input = Stage2Input {
        robot: &job.robot,
        meas,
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
    Ok(doc)
}

/// `--model auto`: the cross-validated choice, which takes most of the job (0.9 of its
/// progress); `None` for a job with its parameters given.
fn choose(
    job: &Prepared,
    meas: &Measurements,
    control: Control<'_>,
) -> Result<Option<AutoChoice>, RunError> {
    if !job.auto {
        return Ok(None);
    }
    let spec = AutoSpec {
        seed: job.assess.seed,
        solver: job.solver,
        ..AutoSpec::default()
    };
    let share = |p: f64| control.report(0.9 * p);
    let chosen = auto::choose(
        &job.robot,
        meas,
        &job.bounds,
        &spec,
        control.with_progress(&share),
    );
    control.checkpoint()?;
    let c = chosen?;
    control.report(0.9);
    Ok(Some(c))
}
