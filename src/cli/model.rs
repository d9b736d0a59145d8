//! `kincal model`: which parameters a model estimates and why the others are frozen.

use super::RobotArg;
use crate::calib::params::{ModelKind, build_model};
use anyhow::{Context, Result};
use serde_json::json;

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
