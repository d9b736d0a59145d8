//! `kincal predict`: where the whole model (geometry and pose-dependent joint errors) puts the
//! tool for rows of joint readings: the robot file as it is, or a Stage 2 result's calibrated
//! robot.

use super::{CLI_MAX_ROWS, RobotArg, read_result};
use crate::dataset::{AngleUnit, Delimiter};
use crate::docs::PredictionDoc;
use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

#[derive(Args, Debug)]
pub struct PredictArgs {
    #[command(flatten)]
    pub robot: RobotArg,
    /// A Stage 2 result (the JSON of `kincal calibrate --json`, or a job's result): predict
    /// with its calibrated robot instead of the robot file as it is.
    #[arg(long)]
    pub result: Option<PathBuf>,
    /// CSV of joint readings with a header naming q1..qn (other columns are ignored).
    #[arg(long)]
    pub joints: PathBuf,
    /// Unit of the joint readings: deg or rad.
    #[arg(long, default_value = "deg", value_name = "deg|rad")]
    pub angle_unit: AngleUnit,
    /// Field separator: comma, semicolon, tab or whitespace (default: detected from the header).
    #[arg(long, value_name = "comma|semicolon|tab|whitespace")]
    pub delimiter: Option<Delimiter>,
    /// Add the tool frame's orientation rx, ry, rz (degrees, R = Rz(rz) Ry(ry) Rx(rx)).
    #[arg(long)]
    pub orientation: bool,
    /// Print {"points":[{"x","y","z"[,"rx","ry","rz"]}, ...]} instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn predict_cmd(a: &PredictArgs) -> Result<()> {
    let robot = a.robot.load()?;
    let result = a.result.as_deref().map(read_result).transpose()?;
    let geo = crate::job::predict::model(result.as_ref(), &robot)?;
    let text = std::fs::read_to_string(&a.joints)
        .with_context(|| format!("cannot read {}", a.joints.display()))?;
    let rows =
        crate::job::predict::joints_from_csv(&text, robot.joints(), a.angle_unit, a.delimiter)
            .with_context(|| a.joints.display().to_string())?;
    let doc = crate::job::predict::predict_with(
        &geo,
        &rows,
        a.orientation,
        CLI_MAX_ROWS,
        &AtomicBool::new(false),
    )?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&doc)?);
    } else {
        print!("{}", table(&doc, a.orientation));
    }
    Ok(())
}

/// The points as a text table: row, x, y, z (mm) and rx, ry, rz (degrees) when asked for.
fn table(doc: &PredictionDoc, orientation: bool) -> String {
    let mut out = format!("{:>6} {:>12} {:>12} {:>12}", "row", "x mm", "y mm", "z mm");
    if orientation {
        out += &format!(" {:>11} {:>11} {:>11}", "rx deg", "ry deg", "rz deg");
    }
    out.push('\n');
    for (i, p) in doc.points.iter().enumerate() {
        out += &format!("{:>6} {:>12.4} {:>12.4} {:>12.4}", i + 1, p.x, p.y, p.z);
        if let (Some(rx), Some(ry), Some(rz)) = (p.rx, p.ry, p.rz) {
            out += &format!(" {rx:>11.5} {ry:>11.5} {rz:>11.5}");
        }
        out.push('\n');
    }
    out
}
