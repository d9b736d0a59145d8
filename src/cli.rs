//! The `kincal` command line: robots, model, simulate, calibrate (and serve).

use crate::calib::objective::Objective;
use crate::calib::params::{Method, ModelKind, Scenario, build_model};
use crate::calib::robots::{Robot, RobotSpec, find_preset, presets};
use crate::calib::solve::SolverKind;
use crate::calib::stage1::StartsFrom;
use crate::calib::synth::{SimRows, SimSpec, simulate};
use crate::dataset::{AngleUnit, LengthUnit};
use crate::report;
use crate::run::{self, JobSpec, Progress, RobotRef, Stage};
use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use serde_json::json;
use std::path::{Path, PathBuf};

mod accounts;
mod database;
pub use database::{DbCmd, db_cmd};
mod files;
pub use accounts::{AuditArgs, UsersCmd, audit_cmd, users_cmd};
mod plan;
pub use files::FileArgs;
pub use plan::{PlanArgs, plan_cmd};

#[derive(Parser, Debug)]
#[command(
    name = "kincal",
    version,
    about = "Kinematic calibration of industrial robots (3DCAL, 1DCAL)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// List the robot presets.
    Robots {
        #[arg(long)]
        json: bool,
    },
    /// Show which parameters a model estimates and why the others are frozen.
    Model {
        #[command(flatten)]
        robot: RobotArg,
        /// dh, dh- or dh--
        #[arg(long)]
        model: String,
        #[arg(long)]
        calibrate_tool: bool,
        #[arg(long)]
        json: bool,
    },
    /// Write a synthetic calibration dataset with known errors.
    Simulate(SimulateArgs),
    /// Calibrate a robot from a dataset (Stage 2), or assess parameters (Stage 1).
    Calibrate(Box<CalibrateArgs>),
    /// Export a Stage 2 result: DH table (json, csv), URDF, or home-position pulses.
    Export(ExportArgs),
    /// Joint values to command so the calibrated robot reaches targets (from a Stage 2 result).
    Correct(CorrectArgs),
    /// Choose which poses to measure: minimise the predicted error after calibration.
    Plan(Box<PlanArgs>),
    /// Run the web service (REST API, job queue, browser GUI).
    Serve(crate::config::ServeArgs),
    /// Run jobs only, with no HTTP: a compute node beside `serve` nodes on the same database.
    Worker(crate::config::WorkerArgs),
    /// Manage the accounts of a server's database (the server need not run).
    #[command(subcommand)]
    Users(UsersCmd),
    /// Show the audit log of a server's database, newest first.
    Audit(AuditArgs),
    /// Move a service's data: `kincal db copy --from kincal.db --to postgres://...`.
    #[command(subcommand)]
    Db(DbCmd),
}

#[derive(Args, Debug, Clone)]
pub struct RobotArg {
    /// A preset: HP20D, MH5-Hi, MH6 (any letter case).
    #[arg(
        long,
        conflicts_with = "robot_file",
        required_unless_present = "robot_file"
    )]
    pub robot: Option<String>,
    /// A robot JSON file: {"name","joints":[{"d","a","alpha","theta"}],"tool":{..}}.
    #[arg(long)]
    pub robot_file: Option<PathBuf>,
}

impl RobotArg {
    pub fn load(&self) -> Result<Robot> {
        match (&self.robot, &self.robot_file) {
            (Some(name), _) => find_preset(name).with_context(|| {
                let names: Vec<String> = presets().into_iter().map(|r| r.name).collect();
                format!("unknown robot '{name}': presets are {}", names.join(", "))
            }),
            (None, Some(path)) => {
                let text = std::fs::read_to_string(path)
                    .with_context(|| format!("cannot read robot file {}", path.display()))?;
                let spec: RobotSpec = serde_json::from_str(&text).with_context(|| {
                    format!("robot file {} is not a valid robot", path.display())
                })?;
                spec.to_robot()
                    .map_err(|e| anyhow::anyhow!("robot file {}: {e}", path.display()))
            }
            (None, None) => bail!("give --robot NAME or --robot-file FILE"),
        }
    }
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    #[command(flatten)]
    pub robot: RobotArg,
    /// 3d (positions) or 1d (radial distances)
    #[arg(long)]
    pub kind: String,
    #[arg(long, default_value_t = 87)]
    pub points: usize,
    /// Measurement noise standard deviation, mm.
    #[arg(long, default_value_t = 0.02)]
    pub noise: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    #[arg(long, default_value_t = 30)]
    pub validation_points: usize,
    /// Standard deviation of unmodeled twist errors, degrees.
    #[arg(long, default_value_t = 0.0)]
    pub unmodeled_deg: f64,
    /// Standard deviation of unmodeled errors in zero-valued lengths, mm.
    #[arg(long, default_value_t = 0.0)]
    pub unmodeled_mm: f64,
    /// Half-range of the random joint angles, degrees.
    #[arg(long, default_value_t = 75.0)]
    pub joint_range: f64,
    #[arg(long)]
    pub out: PathBuf,
    /// Unit of x, y, z or r in the written files: mm, m or in (truth.json stays in mm).
    #[arg(long, default_value = "mm", value_name = "mm|m|in")]
    pub length_unit: LengthUnit,
    /// Unit of the joint values in the written files: deg or rad (truth.json stays in deg).
    #[arg(long, default_value = "deg", value_name = "deg|rad")]
    pub angle_unit: AngleUnit,
}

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
    #[arg(long, value_parser = run::parse_keyword::<run::ModelChoice>)]
    pub model: Option<run::ModelChoice>,
    /// 3D data: distances (eq. 3.9, default) or positions (device frame estimated; auto's default)
    #[arg(long, value_parser = run::parse_keyword::<Objective>)]
    pub objective: Option<Objective>,
    #[arg(long)]
    pub calibrate_tool: bool,
    /// Stage 2: refit without the rows the outlier screen suspects (median + 6 robust sigmas)
    #[arg(long)]
    pub drop_outliers: bool,
    /// tr (trust region, default) or lm (Levenberg-Marquardt)
    #[arg(long, default_value = "tr", value_parser = run::parse_keyword::<SolverKind>)]
    pub solver: SolverKind,
    /// repaired (+-3 deg, +-2 mm) or out-of-box (+-1 deg, +-1 mm)
    #[arg(long, default_value = "repaired", value_parser = run::parse_keyword::<Scenario>)]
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
    #[arg(long, value_parser = run::parse_keyword::<StartsFrom>)]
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
    #[arg(long)]
    pub json: bool,
}

#[derive(Args, Debug)]
pub struct ExportArgs {
    #[command(flatten)]
    pub robot: RobotArg,
    /// The JSON that `kincal calibrate --json` printed.
    #[arg(long)]
    pub result: PathBuf,
    /// json, csv, urdf or pulses
    #[arg(long, default_value = "json")]
    pub format: String,
}

#[derive(Args, Debug)]
pub struct CorrectArgs {
    #[command(flatten)]
    pub robot: RobotArg,
    /// The JSON that `kincal calibrate --json` printed.
    #[arg(long)]
    pub result: PathBuf,
    /// CSV of targets: x,y,z[,rx,ry,rz][,q1..qn as seed] (mm, degrees) or q1..qn (joint targets).
    #[arg(long)]
    pub targets: PathBuf,
    /// Unit of x, y, z in the targets: mm, m or in (the corrections are printed in mm).
    #[arg(long, default_value = "mm", value_name = "mm|m|in")]
    pub length_unit: LengthUnit,
    /// Unit of rx, ry, rz and q1..qn in the targets: deg or rad (printed in degrees).
    #[arg(long, default_value = "deg", value_name = "deg|rad")]
    pub angle_unit: AngleUnit,
}

/// Largest dataset the CLI reads, in rows.
const CLI_MAX_ROWS: usize = 1_000_000;

pub fn robots_cmd(json_out: bool) -> Result<()> {
    let all = presets();
    if json_out {
        let specs: Vec<RobotSpec> = all.iter().map(Robot::to_spec).collect();
        println!("{}", serde_json::to_string_pretty(&specs)?);
        return Ok(());
    }
    for r in all {
        let s = r.to_spec();
        println!("{} ({} joints)", s.name, s.joints.len());
        println!("  link      d mm      a mm  alpha deg  theta offset deg");
        for (i, j) in s.joints.iter().enumerate() {
            println!(
                "  {:>4} {:>9.3} {:>9.3} {:>10.3} {:>17.3}",
                i + 1,
                j.d,
                j.a,
                j.alpha,
                j.theta
            );
        }
        println!(
            "  tool x {:.3} y {:.3} z {:.3} mm",
            s.tool.x, s.tool.y, s.tool.z
        );
    }
    Ok(())
}

pub fn model_cmd(
    robot: &RobotArg,
    model: &str,
    calibrate_tool: bool,
    json_out: bool,
) -> Result<()> {
    let robot = robot.load()?;
    let kind = ModelKind::parse(model)
        .with_context(|| {
            if model.trim().eq_ignore_ascii_case("auto") {
                "model auto depends on the data: `kincal calibrate --model auto` chooses it by cross-validation and lists every candidate".to_string()
            } else {
                format!("unknown model '{model}': use dh, dh- or dh--")
            }
        })?;
    let m = build_model(&robot, kind, calibrate_tool);
    let doc = json!({
        "robot": robot.name,
        "model": kind.as_str(),
        "calibrate_tool": calibrate_tool,
        "parameters": m.selection.names(),
        "frozen": m.frozen.iter().map(|(k, why)| json!({"name": k.name(), "reason": why})).collect::<Vec<_>>(),
    });
    if json_out {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        println!(
            "{} {} model ({} parameters): {}",
            robot.name,
            kind.as_str(),
            m.selection.len(),
            m.selection.names().join(", ")
        );
        for (k, why) in &m.frozen {
            println!("  frozen {:<8} {why}", k.name());
        }
    }
    Ok(())
}

fn write_rows(
    path: &Path,
    rows: &SimRows,
    joints: usize,
    method: Method,
    units: (LengthUnit, AngleUnit),
) -> Result<()> {
    let mut out = String::new();
    let qs: Vec<String> = (1..=joints).map(|i| format!("q{i}")).collect();
    out += &qs.join(",");
    out += if method == Method::ThreeD {
        ",x,y,z\n"
    } else {
        ",r\n"
    };
    let width = if method == Method::ThreeD { 3 } else { 1 };
    for (i, q) in rows.q.chunks(joints).enumerate() {
        let angle = |v: f64| match units.1 {
            AngleUnit::Deg => v.to_degrees(),
            AngleUnit::Rad => v,
        };
        let mut cells: Vec<String> = q.iter().map(|v| format!("{}", angle(*v))).collect();
        cells.extend(
            rows.values[i * width..(i + 1) * width]
                .iter()
                .map(|v| format!("{}", v / units.0.mm_per_unit())),
        );
        out += &cells.join(",");
        out.push('\n');
    }
    std::fs::write(path, out).with_context(|| format!("cannot write {}", path.display()))
}

pub fn simulate_cmd(a: &SimulateArgs) -> Result<()> {
    let robot = a.robot.load()?;
    let method = match a.kind.to_ascii_lowercase().as_str() {
        "3d" => Method::ThreeD,
        "1d" => Method::OneD,
        other => bail!("unknown kind '{other}': use 3d or 1d"),
    };
    let mut spec = SimSpec::new(method, a.points, a.noise, a.seed);
    spec.validation_points = a.validation_points;
    spec.joint_range = a.joint_range.to_radians();
    if a.unmodeled_deg > 0.0 || a.unmodeled_mm > 0.0 {
        spec.unmodeled = Some((a.unmodeled_deg.to_radians(), a.unmodeled_mm));
    }
    let sim = simulate(&robot, &spec).map_err(anyhow::Error::msg)?;
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("cannot create {}", a.out.display()))?;
    let n = robot.joints();
    let units = (a.length_unit, a.angle_unit);
    write_rows(
        &a.out.join("calibration.csv"),
        &sim.calibration,
        n,
        method,
        units,
    )?;
    write_rows(
        &a.out.join("validation.csv"),
        &sim.validation,
        n,
        method,
        units,
    )?;
    let nominal = robot.geometry();
    let errors: Vec<_> = sim
        .errors
        .iter()
        .map(|(k, d)| {
            let conv = |v: f64| if k.is_angle() { v.to_degrees() } else { v };
            json!({"name": k.name(), "unit": if k.is_angle() {"deg"} else {"mm"},
                   "delta": conv(*d), "true_value": conv(nominal.values[k.index(n)] + d)})
        })
        .collect();
    let mut truth = json!({
        "robot": robot.name, "kind": method.as_str(), "points": a.points,
        "validation_points": a.validation_points, "noise_mm": a.noise, "seed": a.seed,
        "errors": errors,
        "file_units": {"length_unit": a.length_unit.as_str(), "angle_unit": a.angle_unit.as_str()},
    });
    if let Some((r, t)) = sim.frame {
        truth["measuring_frame"] = json!({
            "rotation": (0..3).map(|i| (0..3).map(|j| r[(i, j)]).collect::<Vec<_>>()).collect::<Vec<_>>(),
            "translation": [t.x, t.y, t.z],
        });
    }
    if let Some(e) = sim.encoder {
        truth["encoder"] = json!({"x": e.x, "y": e.y, "z": e.z});
    }
    std::fs::write(
        a.out.join("truth.json"),
        serde_json::to_string_pretty(&truth)?,
    )?;
    eprintln!(
        "wrote {}/calibration.csv ({} rows), validation.csv ({} rows), truth.json",
        a.out.display(),
        a.points,
        a.validation_points
    );
    Ok(())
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
    };
    let mut job = run::prepare(&spec, robot, &data)?;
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
    let doc = run::execute(
        &job,
        Progress {
            cancel: None,
            on_progress: Some(&cb),
        },
    )?;
    bar.finish();
    for w in doc.warnings() {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!("{}", serde_json::to_string(&doc)?);
    } else {
        print!("{}", report::table(&doc));
        if let Some(v) = doc.stage2().and_then(|d| d.validation.as_ref()) {
            print!("{}", crate::report_validation::summary(v));
        }
    }
    Ok(())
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

/// A Stage 2 result document written by `kincal calibrate --json` (or a job's stored result).
fn read_result(path: &Path) -> Result<crate::docs::Stage2Doc> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let doc = crate::docs::ResultDoc::from_json(&text)
        .map_err(|e| anyhow::anyhow!("{} is not a kincal result: {e}", path.display()))?;
    match doc {
        crate::docs::ResultDoc::Identify(d) => Ok(*d),
        crate::docs::ResultDoc::Assess(_) => bail!(
            "{}: this needs a Stage 2 (identify) result; Stage 1 only assesses parameters",
            path.display()
        ),
    }
}

pub fn export_cmd(a: &ExportArgs) -> Result<()> {
    let robot = a.robot.load()?;
    let format = crate::post::ExportFormat::parse(&a.format).with_context(|| {
        format!(
            "unknown format '{}': use json, csv, urdf or pulses",
            a.format
        )
    })?;
    let (_, text) = crate::post::export(&read_result(&a.result)?, &robot, format)?;
    print!("{text}");
    if !text.ends_with('\n') {
        println!();
    }
    Ok(())
}

pub fn correct_cmd(a: &CorrectArgs) -> Result<()> {
    let robot = a.robot.load()?;
    let text = std::fs::read_to_string(&a.targets)
        .with_context(|| format!("cannot read {}", a.targets.display()))?;
    let mut targets = crate::post::targets_from_csv(&text, robot.joints())?;
    let (mm, deg) = (a.length_unit.mm_per_unit(), a.angle_unit);
    for t in &mut targets {
        for v in [&mut t.x, &mut t.y, &mut t.z].into_iter().flatten() {
            *v *= mm;
        }
        for v in [&mut t.rx, &mut t.ry, &mut t.rz].into_iter().flatten() {
            *v = deg.to_deg(*v);
        }
        for v in [&mut t.seed, &mut t.q].into_iter().flatten().flatten() {
            *v = deg.to_deg(*v);
        }
    }
    let doc = crate::post::correct(&read_result(&a.result)?, &robot, &targets)?;
    println!("{}", serde_json::to_string_pretty(&doc)?);
    Ok(())
}
