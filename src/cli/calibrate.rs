//! `kincal calibrate`: Stage 2 (or Stage 1 with `--stage assess`) on a data file, with a progress
//! bar on a terminal.

use super::files::{self, FileArgs};
use super::{CLI_MAX_ROWS, RobotArg};
use crate::calib::objective::Objective;
use crate::calib::params::Scenario;
use crate::calib::robots::MassSpec;
use crate::calib::solve::Control;
use crate::calib::solve::SolverKind;
use crate::calib::stage1::StartsFrom;
use crate::job::spec::{JobSpec, RobotRef, Stage};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    #[command(flatten)]
    pub robot: RobotArg,
    /// The calibration data: one file of q1..qn with x,y,z (3D) or r (1D).
    #[arg(
        long,
        required_unless_present = "joints",
        conflicts_with_all = ["joints", "positions"]
    )]
    pub data: Option<PathBuf>,
    /// Instead of --data: a file of joint readings, paired row by row with --positions.
    #[arg(long, requires = "positions")]
    pub joints: Option<PathBuf>,
    /// The positions (x,y,z) or radial distances (r) measured at the rows of --joints. Give it
    /// once per target when several reflectors were measured at every pose (targets 1, 2, ..
    /// in the order given; target k's offset is tool{k}_x, tool{k}_y, tool{k}_z).
    #[arg(long, requires = "joints", action = clap::ArgAction::Append)]
    pub positions: Vec<PathBuf>,
    #[command(flatten)]
    pub files: FileArgs,
    /// Comma-separated parameters to estimate, e.g. a1,a2,theta2.
    #[arg(
        long,
        value_delimiter = ',',
        conflicts_with = "model",
        required_unless_present = "model"
    )]
    pub params: Option<Vec<String>>,
    /// auto (chosen by cross-validation), dh- or dh-- (or dh)
    #[arg(long, value_parser = crate::job::spec::parse_keyword::<crate::job::spec::ModelChoice>)]
    pub model: Option<crate::job::spec::ModelChoice>,
    /// 3D data: distances (eq. 3.9, default) or positions (device frame estimated; auto's default)
    #[arg(long, value_parser = crate::job::spec::parse_keyword::<Objective>)]
    pub objective: Option<Objective>,
    #[arg(long)]
    pub calibrate_tool: bool,
    /// 6D data: stated noise of the positions, mm (weighs them against the orientations)
    #[arg(long, value_name = "MM")]
    pub position_noise_mm: Option<f64>,
    /// 6D data: stated noise of the orientations, degrees
    #[arg(long, value_name = "DEG")]
    pub orientation_noise_deg: Option<f64>,
    /// Stage 2: refit without the rows the outlier screen suspects (median + 6 robust sigmas)
    #[arg(long)]
    pub drop_outliers: bool,
    /// tr (trust region, default) or lm (Levenberg-Marquardt)
    #[arg(long, default_value = "tr", value_parser = crate::job::spec::parse_keyword::<SolverKind>)]
    pub solver: SolverKind,
    /// repaired (+-3 deg, +-2 mm) or out-of-box (+-1 deg, +-1 mm)
    #[arg(long, default_value = "repaired", value_parser = crate::job::spec::parse_keyword::<Scenario>)]
    pub bounds: Scenario,
    /// Bound on the tool translation errors, mm.
    #[arg(long, default_value_t = 10.0)]
    pub tool_bound: f64,
    /// Per-parameter bound override NAME=HALFWIDTH (mm or degrees); repeatable.
    #[arg(long = "bound", value_name = "NAME=V")]
    pub bound: Vec<String>,
    /// identify (Stage 2) or assess (Stage 1)
    #[arg(long, default_value = "identify")]
    pub stage: String,
    #[arg(long)]
    pub starts: Option<usize>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// sa or uniform
    #[arg(long, value_parser = crate::job::spec::parse_keyword::<StartsFrom>)]
    pub starts_from: Option<StartsFrom>,
    /// Variance (unit^2) above which Stage 1 flags a parameter.
    #[arg(long)]
    pub threshold: Option<f64>,
    /// A held-out dataset (same format) to validate the calibration on.
    #[arg(long, conflicts_with_all = ["validate_joints", "validate_positions"])]
    pub validate: Option<PathBuf>,
    /// Instead of --validate: held-out joint readings, paired with --validate-positions.
    #[arg(long, requires = "validate_positions")]
    pub validate_joints: Option<PathBuf>,
    /// The positions or radial distances measured at the rows of --validate-joints (once per
    /// target, in the calibration's order).
    #[arg(long, requires = "validate_joints", action = clap::ArgAction::Append)]
    pub validate_positions: Vec<PathBuf>,
    /// Refuse a job whose estimated cost is above this many Gop (1e9 operations), naming the
    /// cheaper ways to run it; the service's default.
    #[arg(long, default_value_t = crate::calib::cost::DEFAULT_MAX_JOB_GOP)]
    pub max_job_cost: f64,
    /// Stop the job after this many seconds ("time limit"); none by default.
    #[arg(long)]
    pub max_job_secs: Option<f64>,
    /// The payload's mass, kg, behind the compliance's gravity torques (instead of the robot
    /// file's payload).
    #[arg(long, value_name = "KG", allow_hyphen_values = true)]
    pub payload_kg: Option<f64>,
    /// The payload's centre of gravity X,Y,Z in mm in the tool frame (default 0,0,0).
    #[arg(
        long,
        value_name = "X,Y,Z",
        requires = "payload_kg",
        allow_hyphen_values = true
    )]
    pub payload_cog: Option<String>,
    #[arg(long)]
    pub json: bool,
}

/// `--payload-kg` and `--payload-cog` as a payload (checked by `prepare`).
fn payload(a: &CalibrateArgs) -> Result<Option<MassSpec>> {
    let Some(mass_kg) = a.payload_kg else {
        return Ok(None);
    };
    let [x, y, z] = match a.payload_cog.as_deref() {
        None => [0.0; 3],
        Some(s) => {
            let v = s
                .split(',')
                .map(|f| f.trim().parse::<f64>())
                .collect::<Result<Vec<f64>, _>>()
                .ok()
                .and_then(|v| <[f64; 3]>::try_from(v).ok());
            v.with_context(|| format!("--payload-cog {s}: expected X,Y,Z in mm, e.g. 0,0,120"))?
        }
    };
    Ok(Some(MassSpec { mass_kg, x, y, z }))
}

fn parse_overrides(items: &[String]) -> Result<Option<std::collections::BTreeMap<String, f64>>> {
    if items.is_empty() {
        return Ok(None);
    }
    let mut map = std::collections::BTreeMap::new();
    for it in items {
        let (k, v) = it
            .split_once('=')
            .with_context(|| format!("--bound {it}: expected NAME=HALFWIDTH"))?;
        let v: f64 = v
            .trim()
            .parse()
            .with_context(|| format!("--bound {it}: '{v}' is not a number"))?;
        map.insert(k.trim().to_string(), v);
    }
    Ok(Some(map))
}

pub fn calibrate_cmd(a: &CalibrateArgs) -> Result<()> {
    let robot = a.robot.load()?;
    let pair = (a.joints.as_ref(), &a.positions[..]);
    let data = files::read_dataset(
        a.data.as_ref(),
        pair,
        &a.files.options(false)?,
        CLI_MAX_ROWS,
    )?
    .context("give --data FILE, or --joints FILE --positions FILE")?;
    let stage = match a.stage.as_str() {
        "identify" => Stage::Identify,
        "assess" => Stage::Assess,
        s => bail!("unknown stage '{s}': use identify or assess"),
    };
    let spec = JobSpec {
        robot: Some(RobotRef::Name(robot.name.clone())),
        stage,
        params: a.params.clone(),
        model: a.model,
        calibrate_tool: a.calibrate_tool,
        solver: Some(a.solver),
        bounds: Some(a.bounds),
        tool_bound: Some(a.tool_bound),
        bound_overrides: parse_overrides(&a.bound)?,
        starts: a.starts,
        seed: a.seed,
        threshold: a.threshold,
        starts_from: a.starts_from,
        objective: a.objective,
        drop_outliers: a.drop_outliers,
        payload: payload(a)?,
        position_noise_mm: a.position_noise_mm,
        orientation_noise_deg: a.orientation_noise_deg,
    };
    let mut job = crate::job::prepare::prepare(&spec, robot, &data)?;
    let pair = (a.validate_joints.as_ref(), &a.validate_positions[..]);
    let opts = a.files.options(true)?;
    if let Some(v) = files::read_dataset(a.validate.as_ref(), pair, &opts, CLI_MAX_ROWS)? {
        job = job.with_validation(v)?;
    }
    job.check_cost(a.max_job_cost)?;
    let limit = a
        .max_job_secs
        .filter(|s| *s > 0.0 && s.is_finite())
        .map(|s| std::time::Duration::from_secs_f64(s.min(1e9)));
    let job = job.with_time_limit(limit);
    let bar = progress_bar(stage == Stage::Assess);
    let cb = |p: f64| bar.tick(p);
    let doc = crate::job::execute::execute(&job, Control::default().with_progress(&cb))?;
    bar.finish();
    for w in doc.warnings() {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!("{}", serde_json::to_string(&doc)?);
    } else {
        if let Some(d) = doc.stage2() {
            print!("{}", verdict_text(&job, d));
        }
        print!("{}", crate::docs::render::text::table(&doc));
        if let Some(v) = doc.stage2().and_then(|d| d.validation.as_ref()) {
            print!("{}", crate::docs::render::text::summary(v));
        }
    }
    Ok(())
}

/// The verdict lines: the errors of the held-out rows against their joints when validated,
/// else the calibration rows' (when none was dropped).
fn verdict_text(job: &crate::job::prepare::Prepared, d: &crate::docs::Stage2Doc) -> String {
    use crate::docs::render::verdict::{PointJoints, text};
    let data = match (&job.validation, &d.validation) {
        (Some(v), Some(_)) => Some(v),
        (_, None) if d.dropped_lines.is_empty() => Some(&job.dataset),
        _ => None,
    };
    let joints = data.map(|v| PointJoints {
        joints: v.joints,
        q_deg: v.q_deg.clone(),
    });
    text(d, d.model.as_deref(), joints.as_ref())
}

/// A progress bar on stderr that appears only once a run has taken more than a second.
struct DelayedBar {
    bar: indicatif::ProgressBar,
    start: std::time::Instant,
    enabled: bool,
    shown: std::sync::atomic::AtomicBool,
}

fn progress_bar(enabled: bool) -> DelayedBar {
    let bar = indicatif::ProgressBar::with_draw_target(
        Some(1000),
        indicatif::ProgressDrawTarget::hidden(),
    );
    DelayedBar {
        bar,
        start: std::time::Instant::now(),
        enabled,
        shown: false.into(),
    }
}

impl DelayedBar {
    fn tick(&self, p: f64) {
        use std::sync::atomic::Ordering;
        if !self.enabled || self.start.elapsed().as_secs_f64() < 1.0 {
            return;
        }
        if !self.shown.swap(true, Ordering::Relaxed) {
            self.bar
                .set_draw_target(indicatif::ProgressDrawTarget::stderr());
        }
        self.bar.set_position((p * 1000.0) as u64);
    }

    fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
