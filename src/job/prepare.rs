//! `prepare`: checks everything a person could get wrong in a job (before anything is queued)
//! and gives the validated job, ready to run.

use super::spec::{JobSpec, ModelChoice, Stage};
use super::{RunError, invalid};
use crate::calib::cost::{self, CostSpec, CostStage, JobCost};
use crate::calib::kinematics::ParamKind;
use crate::calib::objective::{DEFAULT_NOISE, Measurements, Noise, Objective};
use crate::calib::params::{
    BoundSettings, ModelKind, Scenario, Selection, build_model, build_model_for, parse_selection,
};
use crate::calib::robots::Robot;
use crate::calib::solve::SolverKind;
use crate::calib::stage1::{self, AssessSpec, StartsFrom};
use crate::calib::stage2::{self};
use crate::dataset::Dataset;
use crate::dataset::Source;
use crate::docs::build::JobContext;
use crate::docs::build::TargetStart;
use std::time::Duration;

/// A validated job, ready to run.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub stage: Stage,
    pub robot: Robot,
    /// The robot as given, before 6D data placed the tool's rotation (`place_tool_rotation`):
    /// the nominal robot a validation compares with.
    pub file_robot: Robot,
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
    /// The stated noise of 6D data (positions against orientations).
    pub noise: Noise,
    /// Past this much time the job stops and fails with "time limit" (`--max-job-secs`).
    pub time_limit: Option<Duration>,
}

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
            let meas = self.dataset.measurements().with_noise(self.noise);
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
        Ok(cost::check(&self.cost_spec(), limit)?)
    }

    /// Whether the job is estimated to take at most `QUICK_JOB_CORE_SECONDS` (see there).
    pub fn is_quick(&self) -> bool {
        cost::estimate(&self.cost_spec()).core_seconds() <= QUICK_JOB_CORE_SECONDS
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

/// A job estimated at most this many core-seconds (the estimate runs several times over the
/// real cost) is quick: the service runs it on the thread that took it, at normal priority.
/// Longer ones run on low-priority threads, which every request and every other process on the
/// machine preempts; for a job of milliseconds that only made it wait behind them.
pub const QUICK_JOB_CORE_SECONDS: f64 = 0.02;

/// Inputs of at most this many bytes (some thousands of rows, milliseconds to parse) are
/// parsed on the thread that took them, at normal priority, as `QUICK_JOB_CORE_SECONDS`.
pub const QUICK_PARSE_BYTES: usize = 256 * 1024;

/// Whether the inputs of a job are small enough to parse at once (`QUICK_PARSE_BYTES`).
pub fn quick_to_parse(data: &Source, validation: Option<&Source>) -> bool {
    let bytes = |s: &Source| s.data.len() + s.positions.iter().map(Vec::len).sum::<usize>();
    bytes(data) + validation.map_or(0, bytes) <= QUICK_PARSE_BYTES
}

/// Largest number of Stage 1 starts a job may ask for.
pub const MAX_STARTS: usize = 1000;

/// Checks a request against its robot and data; the request's payload, if any, replaces the
/// robot's.
pub fn prepare(spec: &JobSpec, mut robot: Robot, data: &Dataset) -> Result<Prepared, RunError> {
    if let Some(p) = &spec.payload {
        // The request's payload replaces the robot file's in the masses of the gravity torques.
        robot.masses.payload = Some(p.check("payload").map_err(|e| invalid(e.to_string()))?);
    }
    if data.joints != robot.joints() {
        return Err(invalid(format!(
            "the dataset has {} joint columns (q1..q{}) but robot {} has {} joints",
            data.joints,
            data.joints,
            robot.name,
            robot.joints()
        )));
    }
    let noise = noise_of(spec)?;
    let meas = data.measurements().with_noise(noise);
    let file_robot = robot.clone();
    let (mut robot, targets) = fit_targets(robot, data, &meas)?;
    let auto = spec.model == Some(ModelChoice::Auto);
    let six_d = meas.has_rotations();
    let (selection, model) = selection_of(spec, &robot, &targets, six_d)?;
    if six_d
        && (auto
            || selection
                .kinds
                .iter()
                .any(|k| matches!(k, ParamKind::ToolRx | ParamKind::ToolRy | ParamKind::ToolRz)))
    {
        place_tool_rotation(&mut robot, &meas);
    }
    let solver = spec.solver.unwrap_or(SolverKind::TrustRegion);
    let bounds = bounds_of(spec, &robot, &selection, targets.len())?;
    let objective = objective_of(spec, auto, six_d, data.kind)?;
    let mut assess = assess_spec(spec)?;
    assess.objective = match &spec.objective {
        _ if six_d => objective,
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
        file_robot,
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
        noise,
        time_limit: None,
    })
}

/// The parameters a job estimates, from its `params` or its `model` (with `auto`, none yet:
/// the choice makes them).
fn selection_of(
    spec: &JobSpec,
    robot: &Robot,
    targets: &[TargetStart],
    six_d: bool,
) -> Result<(Selection, Option<ModelKind>), RunError> {
    Ok(match (&spec.params, &spec.model) {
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
            let mut sel = build_model_for(robot, kind, spec.calibrate_tool, six_d).selection;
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
    })
}

/// The objective a job fits: as asked, else positions for 6D data and for auto on 3D data,
/// else distances; refused where the data cannot take it.
fn objective_of(
    spec: &JobSpec,
    auto: bool,
    six_d: bool,
    kind: crate::calib::params::Method,
) -> Result<Objective, RunError> {
    let objective = match spec.objective {
        None if six_d => Objective::Positions,
        Some(Objective::Distances) if six_d => {
            return Err(invalid(
                "the data has orientation columns (6D), which only the positions objective fits: give objective positions, or leave it out",
            ));
        }
        None if auto && kind == crate::calib::params::Method::ThreeD => Objective::Positions,
        None => Objective::Distances,
        Some(o) => o,
    };
    if objective == Objective::Positions && kind == crate::calib::params::Method::OneD {
        return Err(invalid(
            "objective positions needs 3D data (x,y,z); 1D data always fits radial distances",
        ));
    }
    Ok(objective)
}

/// 6D data with the tool's angles estimated: starts them at the closed-form rotation the data
/// gives (`calib::tool_start`), which may be far from the robot file's (a probe or a triad of
/// reflectors mounted at any angle), so the bounds Omega are about the data's start.
fn place_tool_rotation(robot: &mut Robot, meas: &Measurements) {
    if let Some(r) = crate::calib::tool_start::starting_tool_rotation(&robot.geometry(), meas) {
        let [rx, ry, rz] = crate::calib::objective::rotation_angles(&r);
        (robot.tool.rx, robot.tool.ry, robot.tool.rz) = (rx, ry, rz);
    }
}

/// The stated noise of a job's 6D data: each given value positive and finite.
fn noise_of(spec: &JobSpec) -> Result<Noise, RunError> {
    let check = |field: &str, v: Option<f64>, default: f64| match v {
        None => Ok(default),
        Some(v) if v.is_finite() && v > 0.0 => Ok(v),
        Some(v) => Err(invalid(format!(
            "{field} must be a positive finite number, got {v}"
        ))),
    };
    let d = DEFAULT_NOISE;
    Ok(Noise {
        position_mm: check("position_noise_mm", spec.position_noise_mm, d.position_mm)?,
        orientation_rad: check(
            "orientation_noise_deg",
            spec.orientation_noise_deg,
            d.orientation_rad.to_degrees(),
        )?
        .to_radians(),
    })
}

/// The bounds Omega of a job: its scenario, tool bound and per-parameter overrides, each
/// parameter named being one the data has a target for.
fn bounds_of(
    spec: &JobSpec,
    robot: &Robot,
    selection: &Selection,
    targets: usize,
) -> Result<BoundSettings, RunError> {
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
        targets,
    )?;
    BoundSettings::new(scenario, spec.tool_bound.unwrap_or(10.0), overrides)
        .map_err(|e| invalid(e.to_string()))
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

/// Parses the stored datasets and runs `prepare` (plus the validation set, if any): the same
/// checks at submission and in the worker.
pub fn prepare_job(
    spec: &JobSpec,
    robot: Robot,
    data: &Source,
    validation: Option<&Source>,
) -> Result<Prepared, RunError> {
    // The worker parses what the submission parsed: the second time is a copy (`cache`).
    let data = crate::dataset::cache::parse(data, usize::MAX)
        .map_err(|e| invalid(format!("dataset: {e}")))?;
    let mut prepared = prepare(spec, robot, &data)?;
    if let Some(v) = validation {
        let v = crate::dataset::cache::parse(v, usize::MAX)
            .map_err(|e| invalid(format!("validation dataset: {e}")))?;
        prepared = prepared.with_validation(Dataset::clone(&v))?;
    }
    Ok(prepared)
}
