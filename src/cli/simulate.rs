//! `kincal simulate`: a synthetic dataset with known errors.

use super::RobotArg;
use crate::calib::params::Method;
use crate::calib::synth::{SimRows, SimSpec, simulate};
use crate::dataset::{AngleUnit, LengthUnit};
use anyhow::{Context, Result, bail};
use clap::Args;
use serde_json::json;
use std::path::{Path, PathBuf};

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
    /// Half-range of the random joint angles, degrees, within the robot's joint limits.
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
            json!({"name": k.name(), "unit": k.unit(),
                   "delta": k.to_user(*d), "true_value": k.to_user(nominal.values[k.index(n)] + d)})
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
