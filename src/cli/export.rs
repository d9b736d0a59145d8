//! `kincal export`: a Stage 2 result as a DH table, URDF or home pulses.

use super::{RobotArg, read_result};
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;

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

pub fn export_cmd(a: &ExportArgs) -> Result<()> {
    let robot = a.robot.load()?;
    let format = crate::job::post::ExportFormat::parse(&a.format).with_context(|| {
        format!(
            "unknown format '{}': use json, csv, urdf or pulses",
            a.format
        )
    })?;
    let (_, text) = crate::job::post::export(&read_result(&a.result)?, &robot, format)?;
    print!("{text}");
    if !text.ends_with('\n') {
        println!();
    }
    Ok(())
}
