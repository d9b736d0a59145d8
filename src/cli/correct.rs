//! `kincal correct`: the joints to command so the calibrated robot reaches targets.

use super::{RobotArg, read_result};
use crate::dataset::{AngleUnit, LengthUnit};
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;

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

pub fn correct_cmd(a: &CorrectArgs) -> Result<()> {
    let robot = a.robot.load()?;
    let text = std::fs::read_to_string(&a.targets)
        .with_context(|| format!("cannot read {}", a.targets.display()))?;
    let mut targets = crate::job::post::targets_from_csv(&text, robot.joints())?;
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
    let doc = crate::job::post::correct(&read_result(&a.result)?, &robot, &targets)?;
    println!("{}", serde_json::to_string_pretty(&doc)?);
    Ok(())
}
