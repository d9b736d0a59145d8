//! One calibration job from request to JSON, shared by `kincal calibrate` and the service's
//! worker so both give the same answer: `prepare` checks everything a person could get wrong
//! (before anything is queued), `execute` runs Stage 1 or Stage 2 and renders the result.

use crate::calib::auto::{self, AutoChoice, AutoSpec};
use crate::calib::cost::{self, CostSpec, CostStage, JobCost};
use crate::calib::kinematics::ParamKind;
use crate::calib::objective::{Measurements, Objective};
use crate::calib::outliers;
use crate::calib::params::{
    BoundSettings, ModelKind, Scenario, Selection, build_model, parse_selection,
};
use crate::calib::robots::{Robot, RobotSpec};
use crate::calib::solve::{Control, Settings, SolverKind};
use crate::calib::stage1::{self, AssessSpec, StartsFrom};
use crate::calib::stage2::{self, CalibError, Stage2Input};
use crate::dataset::Dataset;
use crate::docs::{ResultDoc, Stage2Doc};
use crate::post::PostError;
use crate::report::{self, JobContext};
use crate::screen;
use serde::{Deserialize, Serialize};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

/// Stage 2 (`identify`, the default) or Stage 1 (`assess`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    #[default]
    Identify,
    Assess,
}

/// `model` of a job: `auto` (chosen by cross-validation in Stage 2) or a DH error model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelChoice {
    Auto,
    Kind(ModelKind),
}

impl ModelChoice {
    pub fn parse(s: &str) -> Option<Self> {
        if s.trim().eq_ignore_ascii_case("auto") {
            return Some(ModelChoice::Auto);
        }
        ModelKind::parse(s).map(ModelChoice::Kind)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            ModelChoice::Auto => "auto",
            ModelChoice::Kind(k) => k.as_str(),
        }
    }
}

/// The keywords of a job request as serde enums: written as their canonical word, read from
/// any spelling `parse` takes (any case, surrounding blanks), refused with the words to use.
macro_rules! keyword_serde {
    ($($ty:ty => $what:literal, $choices:literal;)*) => {$(
        impl Serialize for $ty {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.as_str())
            }
        }

        impl<'de> Deserialize<'de> for $ty {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let s = String::deserialize(d)?;
                <$ty>::parse(&s).ok_or_else(|| serde::de::Error::custom(keyword_error($what, &s, $choices)))
            }
        }
    )*};
}

keyword_serde! {
    ModelChoice => "model", "auto, dh, dh- or dh--";
    SolverKind => "solver", "tr or lm";
    Scenario => "bounds", "repaired or out-of-box";
    Objective => "objective", "distances or positions";
    StartsFrom => "starts_from", "sa or uniform";
}

/// "unknown model 'x': use auto, dh, dh- or dh--", with a long value cut short.
pub fn keyword_error(what: &str, given: &str, choices: &str) -> String {
    let given = given.trim();
    let shown: String = given.chars().take(40).collect();
    let more = if shown.len() < given.len() { "..." } else { "" };
    format!(
        "unknown {what} '{}{more}': use {choices}",
        shown.escape_debug()
    )
}

/// Parses a keyword given on the command line (clap's value parser).
pub fn parse_keyword<T: for<'de> Deserialize<'de>>(s: &str) -> Result<T, String> {
    T::deserialize(serde::de::value::StrDeserializer::<serde::de::value::Error>::new(s))
        .map_err(|e| e.to_string())
}

/// A robot by preset/saved name, or given whole.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum RobotRef {
    Name(String),
    Spec(RobotSpec),
}

/// What a client asks for; the same fields as the CLI's flags.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    pub robot: Option<RobotRef>,
    #[serde(default)]
    pub stage: Stage,
    pub params: Option<Vec<String>>,
    pub model: Option<ModelChoice>,
    #[serde(default)]
    pub calibrate_tool: bool,
    pub solver: Option<SolverKind>,
    pub bounds: Option<Scenario>,
    pub tool_bound: Option<f64>,
    /// Per-parameter half-widths of Omega (mm or degrees).
    pub bound_overrides: Option<std::collections::BTreeMap<String, f64>>,
    pub starts: Option<usize>,
    pub seed: Option<u64>,
    pub threshold: Option<f64>,
    pub starts_from: Option<StartsFrom>,
    /// 3D data: `distances` (eq. 3.9, the default) or `positions` (device frame estimated;
    /// the default with `model: auto`).
    pub objective: Option<Objective>,
    /// Stage 2: refit without the rows the outlier screen suspects.
    #[serde(default)]
    pub drop_outliers: bool,
}

/// A validated job, ready to run.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub stage: Stage,
    pub robot: Robot,
    pub dataset: Dataset,
    pub selection: Selection,
    pub model: Option<ModelKind>,
    /// `model: auto`: the selection is chosen by cross-validation when the job runs.
    pub auto: bool,
    pub objective: Objective,
    pub calibrate_tool: bool,
    pub bounds: BoundSettings,
    pub solver: SolverKind,
    pub assess: AssessSpec,
    /// Held-out data to validate a Stage 2 result on.
    pub validation: Option<Dataset>,
    /// Refit without the outlier screen's suspects.
    pub drop_outliers: bool,
    /// The data's targets (reflectors), in order: label and where the start offset came from.
    pub targets: Vec<TargetStart>,
    /// Past this much time the job stops and fails with "time limit" (`--max-job-secs`).
    pub time_limit: Option<Duration>,
}

pub use crate::report::TargetStart;

/// Gives `robot` one extra target per extra target of `data`: the robot file's `targets`
/// where given, else an offset placed from the data through the nominal model.
fn fit_targets(
    mut robot: Robot,
    data: &Dataset,
    meas: &Measurements,
) -> Result<(Robot, Vec<TargetStart>), RunError> {
    let labels = data.target_labels();
    let extra = labels.len() - 1;
    if robot.targets.len() > extra {
        robot.targets.truncate(extra);
    }
    let declared = robot.targets.len();
    if extra > declared {
        let known: Vec<Option<[f64; 3]>> = robot.targets.iter().copied().map(Some).collect();
        let mut base = robot.clone();
        base.targets.clear();
        let offsets =
            crate::calib::targets::starting_offsets(&base.geometry(), meas, &known)
                .ok_or_else(|| {
                    invalid(format!(
                        "the data's {} targets could not be placed on the tool (each needs rows of its own beside the first target's)",
                        labels.len()
                    ))
                })?;
        robot.targets = offsets;
    }
    let t = &robot.tool;
    let starts = labels
        .into_iter()
        .enumerate()
        .map(|(k, label)| TargetStart {
            label,
            offset: if k == 0 {
                [t.x, t.y, t.z]
            } else {
                robot.targets[k - 1]
            },
            from: if k <= declared { "robot" } else { "data" },
        })
        .collect();
    Ok((robot, starts))
}

/// Refuses parameters of targets the data does not have.
fn check_targets<'a>(
    kinds: impl IntoIterator<Item = &'a ParamKind>,
    targets: usize,
) -> Result<(), RunError> {
    for k in kinds {
        if let ParamKind::Target(t, _) = k
            && *t >= targets
        {
            return Err(invalid(format!(
                "parameter '{}' is the offset of target {}, but the data has {targets} target{} (a target column names them)",
                k.name(),
                t + 1,
                if targets == 1 { "" } else { "s" }
            )));
        }
    }
    Ok(())
}

impl Prepared {
    /// What the result documents say about this job (`crate::report`).
    pub fn context(&self) -> JobContext<'_> {
        JobContext {
            robot: &self.robot,
            model: self.model,
            calibrate_tool: self.calibrate_tool,
            solver: self.solver,
            bounds: &self.bounds,
            points: self.dataset.points(),
            method: self.dataset.kind,
            selection: &self.selection,
            targets: &self.targets,
            assess: &self.assess,
        }
    }

    /// Stops the job once it has run for `limit` (see `execute`).
    pub fn with_time_limit(mut self, limit: Option<Duration>) -> Self {
        self.time_limit = limit;
        self
    }

    /// What the job is expected to cost (`calib::cost`), from its points, parameters, starts
    /// and options.
    pub fn cost_spec(&self) -> CostSpec {
        let meas_rows = self.dataset.points();
        let (distinct, pairs) = {
            let meas = self.dataset.measurements();
            (meas.distinct_poses(), meas.residual_count())
        };
        let full_model = if self.auto {
            Some(
                build_model(&self.robot, ModelKind::Dh, true)
                    .selection
                    .len(),
            )
        } else {
            None
        };
        CostSpec {
            method: self.dataset.kind,
            rows: meas_rows,
            poses: distinct,
            pairs,
            params: self.selection.len(),
            objective: self.objective,
            stage: match self.stage {
                Stage::Identify => CostStage::Identify,
                Stage::Assess => CostStage::Assess {
                    starts: self.assess.starts,
                    objective: self.assess.objective,
                    annealing: match self.assess.starts_from {
                        StartsFrom::Sa => self.assess.sa.iterations,
                        StartsFrom::Uniform => 0,
                    },
                    tr_iterations: self.assess.tr_iterations,
                },
            },
            auto: full_model,
            drop_outliers: self.drop_outliers,
            validation_rows: self.validation.as_ref().map_or(0, |v| v.points()),
        }
    }

    /// Refuses a job whose estimated cost is above `limit` (work units, see `calib::cost`),
    /// naming the cheaper ways to run it.
    pub fn check_cost(&self, limit: f64) -> Result<JobCost, RunError> {
        cost::check(&self.cost_spec(), limit).map_err(RunError::Invalid)
    }
    /// Adds a held-out validation dataset (same robot, same kind of measurement).
    pub fn with_validation(mut self, data: Dataset) -> Result<Self, RunError> {
        if self.stage != Stage::Identify {
            return Err(invalid("validation needs a Stage 2 (identify) job"));
        }
        // Either kind validates either: the calibrated geometry is what is judged (a 1D
        // calibration on held-out 3D points, or 3D on radii with the encoder located anew).
        if data.joints != self.robot.joints() {
            return Err(invalid(format!(
                "the validation data has {} joint columns but robot {} has {} joints",
                data.joints,
                self.robot.name,
                self.robot.joints()
            )));
        }
        self.validation = Some(data);
        Ok(self)
    }
}

/// Why a job was refused or stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    /// The request or data cannot be calibrated as asked (a client error).
    #[error("{0}")]
    Invalid(String),
    #[error("cancelled")]
    Cancelled,
    /// The job ran past its time limit (`--max-job-secs`) and was stopped.
    #[error("{0}")]
    TimeLimit(String),
}

impl From<CalibError> for RunError {
    fn from(e: CalibError) -> Self {
        match e {
            CalibError::Refused(m) => RunError::Invalid(m),
            CalibError::Cancelled => RunError::Cancelled,
            CalibError::TimeLimit => RunError::TimeLimit(e.to_string()),
        }
    }
}

impl From<PostError> for RunError {
    fn from(e: PostError) -> Self {
        match e {
            PostError::Invalid(m) => RunError::Invalid(m),
            PostError::Cancelled => RunError::Cancelled,
        }
    }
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

fn invalid(m: impl Into<String>) -> RunError {
    RunError::Invalid(m.into())
}

/// Largest number of Stage 1 starts a job may ask for.
pub const MAX_STARTS: usize = 1000;

/// Checks a request against its robot and data.
pub fn prepare(spec: &JobSpec, robot: Robot, data: &Dataset) -> Result<Prepared, RunError> {
    if data.joints != robot.joints() {
        return Err(invalid(format!(
            "the dataset has {} joint columns (q1..q{}) but robot {} has {} joints",
            data.joints,
            data.joints,
            robot.name,
            robot.joints()
        )));
    }
    let meas = data.measurements();
    let (robot, targets) = fit_targets(robot, data, &meas)?;
    let auto = spec.model == Some(ModelChoice::Auto);
    let (selection, model) = match (&spec.params, &spec.model) {
        (Some(_), Some(_)) => return Err(invalid("give either params or model, not both")),
        (None, None) => {
            return Err(invalid(
                "give params (a list of parameter names) or model (auto, dh, dh- or dh--)",
            ));
        }
        (None, Some(ModelChoice::Auto)) => (Selection::new(Vec::new(), robot.joints()), None),
        (Some(p), None) => (
            parse_selection(p, robot.joints()).map_err(|e| invalid(e.to_string()))?,
            None,
        ),
        (None, Some(ModelChoice::Kind(kind))) => {
            let kind = *kind;
            let mut sel = build_model(&robot, kind, spec.calibrate_tool).selection;
            // Offsets placed from the data are estimates, never known: fitted even when the
            // tool is taken as known.
            for (k, t) in targets.iter().enumerate().skip(1) {
                for axis in 0..3 {
                    let kind = ParamKind::Target(k, axis);
                    if t.from == "data" && !sel.kinds.contains(&kind) {
                        sel.kinds.push(kind);
                    }
                }
            }
            (Selection::new(sel.kinds, robot.joints()), Some(kind))
        }
    };
    let solver = spec.solver.unwrap_or(SolverKind::TrustRegion);
    let scenario = spec.bounds.unwrap_or(Scenario::Repaired);
    let mut overrides = Vec::new();
    for (name, v) in spec.bound_overrides.iter().flatten() {
        let k = ParamKind::parse(name, robot.joints())
            .ok_or_else(|| invalid(format!("bound_overrides: unknown parameter '{name}'")))?;
        overrides.push((k, *v));
    }
    check_targets(
        selection
            .kinds
            .iter()
            .chain(overrides.iter().map(|(k, _)| k)),
        targets.len(),
    )?;
    let bounds = BoundSettings::new(scenario, spec.tool_bound.unwrap_or(10.0), overrides)
        .map_err(|e| invalid(e.to_string()))?;
    let objective = match spec.objective {
        None if auto && data.kind == crate::calib::params::Method::ThreeD => Objective::Positions,
        None => Objective::Distances,
        Some(o) => o,
    };
    if objective == Objective::Positions && data.kind == crate::calib::params::Method::OneD {
        return Err(invalid(
            "objective positions needs 3D data (x,y,z); 1D data always fits radial distances",
        ));
    }
    let mut assess = assess_spec(spec)?;
    assess.objective = match &spec.objective {
        Some(_) => objective,
        None => stage1::default_objective(&meas),
    };
    match (spec.stage, auto) {
        (Stage::Assess, true) => {
            return Err(invalid(
                "model auto runs Stage 2 (identify): it chooses the parameters itself; Stage 1 (assess) takes params or a model dh, dh- or dh--",
            ));
        }
        (Stage::Identify, true) => {
            stage2::check_minimum(&robot, &meas, &selection, Objective::Positions)?
        }
        (Stage::Identify, false) => stage2::check_selection(&robot, &meas, &selection)?,
        (Stage::Assess, false) => stage1::check(&robot, &meas, &selection, &assess)?,
    }
    if spec.drop_outliers && spec.stage == Stage::Assess {
        return Err(invalid(
            "drop_outliers needs a Stage 2 (identify) job: Stage 1 (assess) screens no residuals",
        ));
    }
    Ok(Prepared {
        stage: spec.stage,
        robot,
        dataset: data.clone(),
        selection,
        model,
        auto,
        objective,
        calibrate_tool: spec.calibrate_tool || auto,
        bounds,
        solver,
        assess,
        validation: None,
        drop_outliers: spec.drop_outliers,
        targets,
        time_limit: None,
    })
}

fn assess_spec(spec: &JobSpec) -> Result<AssessSpec, RunError> {
    let mut a = AssessSpec::default();
    if let Some(s) = spec.starts {
        if !(1..=MAX_STARTS).contains(&s) {
            return Err(invalid(format!(
                "starts must be 1 to {MAX_STARTS}, got {s}"
            )));
        }
        a.starts = s;
    }
    if let Some(seed) = spec.seed {
        a.seed = seed;
    }
    if let Some(t) = spec.threshold {
        if !(t.is_finite() && t > 0.0) {
            return Err(invalid(format!(
                "threshold must be a positive variance, got {t}"
            )));
        }
        a.threshold = t;
    }
    if let Some(s) = spec.starts_from {
        a.starts_from = s;
    }
    Ok(a)
}

/// One Stage 2 fit (or two, with `drop_outliers`): the document with the outlier screen and
/// the validation.
fn identify(
    job: &Prepared,
    input: &Stage2Input<'_>,
    control: Control<'_>,
) -> Result<Stage2Doc, RunError> {
    let res = stage2::calibrate(input, control)?;
    checkpoint(control)?;
    let mut doc = report::stage2_doc(&job.context(), &res);
    let scr = screen::screen_fit(input.meas, &res);
    checkpoint(control)?;
    let suspects = scr.as_ref().map_or(&[][..], |s| &s.suspects[..]);
    let validate = |doc: &mut Stage2Doc| -> Result<(), RunError> {
        if let Some(v) = &job.validation {
            checkpoint(control)?;
            doc.validation = Some(crate::post::validate(doc, &job.robot, v)?);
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
        let mut refit = report::stage2_doc(&job.context(), &res2);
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
    let meas = job.dataset.measurements();
    let control = Control::new(progress.cancel, deadline);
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
                doc.auto = Some(report::auto_doc(c));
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
            ResultDoc::Assess(Box::new(report::stage1_doc(&job.context(), &res)))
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

/// Most rows outside the joint limits named one by one in the warnings.
const LIMIT_WARNINGS_LISTED: usize = 10;

/// Warnings (not refusals) for rows of `data` whose joint readings lie outside the robot's
/// limits: line, joint, reading and the range, in degrees.
pub fn limit_warnings(robot: &Robot, data: &Dataset, what: &str) -> Vec<String> {
    let Some(lim) = &robot.limits else {
        return Vec::new();
    };
    let q: Vec<f64> = data.q_deg.iter().map(|v| v.to_radians()).collect();
    let rows = robot.outside_limits(&q);
    let mut out: Vec<String> = rows
        .iter()
        .take(LIMIT_WARNINGS_LISTED)
        .map(|&(row, j)| {
            let [lo, hi] = lim[j].map(f64::to_degrees);
            format!(
                "{what} line {}: joint {} reads {} deg, outside robot {}'s limits [{lo:.1}, {hi:.1}] deg",
                data.lines.get(row).copied().unwrap_or(row as u64 + 1),
                j + 1,
                data.q_row(row)[j],
                robot.name
            )
        })
        .collect();
    if rows.len() > LIMIT_WARNINGS_LISTED {
        out.push(format!(
            "{what}: {} more rows outside the joint limits ({} in all)",
            rows.len() - LIMIT_WARNINGS_LISTED,
            rows.len()
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn keywords_read_any_spelling_and_are_written_canonically() {
        let spec: JobSpec = serde_json::from_value(json!({
            "model": " DH(-) ", "solver": "Levenberg-Marquardt", "bounds": "out_of_box",
            "objective": "POSITIONS", "starts_from": "uniform"
        }))
        .unwrap();
        assert_eq!(spec.model, Some(ModelChoice::Kind(ModelKind::DhMinus)));
        assert_eq!(spec.solver, Some(SolverKind::LevenbergMarquardt));
        let v = serde_json::to_value(&spec).unwrap();
        assert_eq!(v["model"], "dh-");
        assert_eq!(v["solver"], "lm");
        assert_eq!(v["bounds"], "out-of-box");
        assert_eq!(v["objective"], "positions");
        assert_eq!(v["starts_from"], "uniform");
        let auto: JobSpec = serde_json::from_value(json!({ "model": "Auto" })).unwrap();
        assert_eq!(auto.model, Some(ModelChoice::Auto));
    }

    #[test]
    fn a_wrong_keyword_names_the_field_and_the_words_to_use() {
        let e = serde_json::from_value::<JobSpec>(json!({ "solver": "newton" })).unwrap_err();
        assert!(
            e.to_string()
                .contains("unknown solver 'newton': use tr or lm"),
            "{e}"
        );
        let long = "x".repeat(10_000);
        let e = serde_json::from_value::<JobSpec>(json!({ "model": long })).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("unknown model 'xxxx") && msg.contains("...'"),
            "{msg}"
        );
        assert!(
            msg.len() < 200,
            "a long value is cut short: {} bytes",
            msg.len()
        );
        assert_eq!(
            parse_keyword::<Scenario>("repaired"),
            Ok(Scenario::Repaired)
        );
        assert!(
            parse_keyword::<StartsFrom>("random")
                .unwrap_err()
                .contains("sa or uniform")
        );
    }
}
