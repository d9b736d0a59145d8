//! The `kincal` command line: one file per command; `run` dispatches.

mod audit;
mod audit_archive;
mod calibrate;
mod correct;
mod db;
mod db_arg;
mod export;
mod files;
mod model;
mod plan;
mod predict;
mod robots;
mod simulate;
mod users;

use audit::AuditArgs;
use calibrate::CalibrateArgs;
use correct::CorrectArgs;
use db::DbCmd;
use export::ExportArgs;
use plan::PlanArgs;
use predict::PredictArgs;
use simulate::SimulateArgs;
use users::UsersCmd;

use crate::calib::robots::{Robot, RobotSpec, find_preset, presets};
use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};

#[derive(Parser, Debug)]
#[command(
    name = "kincal",
    version,
    about = "Kinematic calibration of industrial robots (3DCAL, 1DCAL)"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// How log lines (on stderr) are written: `text` for people, `json` (one object a line:
    /// timestamp, level, target, fields) for log shippers.
    #[arg(long, global = true, env = "KINCAL_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
}

/// `--log-format`.
#[derive(clap::ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogFormat {
    Text,
    Json,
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
    /// Where the whole model puts the tool for joint readings (a robot file, or a Stage 2
    /// result's calibrated robot): x, y, z in mm, and rx, ry, rz with --orientation.
    Predict(PredictArgs),
    /// Choose which poses to measure: minimise the predicted error after calibration.
    Plan(Box<PlanArgs>),
    /// Run the web service (REST API, job queue, browser GUI).
    Serve(crate::config::ServeArgs),
    /// Run jobs only, with no HTTP: a compute node beside `serve` nodes on the same database.
    Worker(crate::config::WorkerArgs),
    /// Manage the accounts of a server's database (the server need not run).
    #[command(subcommand)]
    Users(UsersCmd),
    /// Show the audit log of a server's database, newest first; `kincal audit archive` moves
    /// old entries to a file.
    Audit(AuditArgs),
    /// A service's data: `kincal db copy` to PostgreSQL, `kincal db backup`, `kincal db restore`.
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

/// Largest dataset the CLI reads, in rows.
const CLI_MAX_ROWS: usize = 1_000_000;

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

/// Runs one command line to its end.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Robots { json } => robots::robots_cmd(json),
        Command::Model {
            robot,
            model,
            calibrate_tool,
            json,
        } => model::model_cmd(&robot, &model, calibrate_tool, json),
        Command::Simulate(a) => simulate::simulate_cmd(&a),
        Command::Calibrate(a) => calibrate::calibrate_cmd(&a),
        Command::Export(a) => export::export_cmd(&a),
        Command::Correct(a) => correct::correct_cmd(&a),
        Command::Predict(a) => predict::predict_cmd(&a),
        Command::Users(c) => users::users_cmd(&c),
        Command::Audit(a) => audit::audit_cmd(&a),
        Command::Db(c) => db::db_cmd(&c),
        Command::Plan(a) => plan::plan_cmd(&a),
        Command::Serve(a) => tokio::runtime::Runtime::new()?.block_on(crate::startup::serve(a)),
        Command::Worker(a) => tokio::runtime::Runtime::new()?.block_on(crate::startup::work(a)),
    }
}
