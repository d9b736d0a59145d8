//! `kincal plan`: which poses to measure (see `calib::plan`).

use super::RobotArg;
use crate::calib::solve::Control;
use crate::job::plan::{self, PlanRequest};
use crate::job::spec::parse_keyword;
use anyhow::{Context, Result, bail};
use clap::Args;
use std::collections::BTreeMap;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct PlanArgs {
    #[command(flatten)]
    pub robot: RobotArg,
    /// 3d (positions) or 1d (radial distances)
    #[arg(long)]
    pub kind: String,
    /// Number of poses, or auto (with --target-um) for the fewest that reach the target.
    #[arg(long)]
    pub points: String,
    /// With --points auto: the RMS validation error to reach, micrometres.
    #[arg(long)]
    pub target_um: Option<f64>,
    /// With --points auto: the most poses to try.
    #[arg(long)]
    pub max_points: Option<usize>,
    /// auto, dh, dh- or dh--
    #[arg(long, conflicts_with = "params", required_unless_present = "params")]
    pub model: Option<String>,
    #[arg(long)]
    pub calibrate_tool: bool,
    /// Comma-separated parameters to estimate, instead of --model.
    #[arg(long, value_delimiter = ',')]
    pub params: Option<Vec<String>>,
    /// 3D: distances (default) or positions (auto's default)
    #[arg(long)]
    pub objective: Option<String>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Candidate poses drawn within the limits (default 2000, at least twice the points).
    #[arg(long)]
    pub candidates: Option<usize>,
    /// Measurement noise, micrometres per axis (3D) or radially (1D).
    #[arg(long, default_value_t = 20.0)]
    pub noise_um: f64,
    /// A joint's range instead of the robot's, degrees: q2=-60:80 (repeatable).
    #[arg(long = "limit", value_name = "qJ=MIN:MAX")]
    pub limit: Vec<String>,
    /// Tool-point box in the base frame, mm: xmin:xmax,ymin:ymax,zmin:zmax
    #[arg(long)]
    pub workspace: Option<String>,
    /// 1D: the encoder location x,y,z (mm, base frame); proposed when left out.
    #[arg(long, value_delimiter = ',')]
    pub encoder: Option<Vec<f64>>,
    /// Also print the predicted error against N (planned and random poses).
    #[arg(long)]
    pub curve: bool,
    /// Print the plan as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Where to write the poses: CSV with q1..qn in degrees.
    #[arg(long)]
    pub out: PathBuf,
}

fn range(what: &str, s: &str) -> Result<[f64; 2]> {
    let (a, b) = s
        .split_once(':')
        .with_context(|| format!("{what} '{s}': expected MIN:MAX"))?;
    let num = |v: &str| {
        v.trim()
            .parse::<f64>()
            .with_context(|| format!("{what} '{s}': '{v}' is not a number"))
    };
    Ok([num(a)?, num(b)?])
}

fn request(a: &PlanArgs) -> Result<PlanRequest> {
    let (points, target_um) = match (a.points.trim(), a.target_um) {
        ("auto", Some(t)) => (None, Some(t)),
        ("auto", None) => bail!("--points auto needs --target-um X"),
        (n, t) => {
            if t.is_some() {
                bail!("--target-um goes with --points auto");
            }
            let n = n
                .parse()
                .with_context(|| format!("--points '{n}': give a number or auto"))?;
            (Some(n), None)
        }
    };
    let mut limits = BTreeMap::new();
    for l in &a.limit {
        let (j, r) = l
            .split_once('=')
            .with_context(|| format!("--limit {l}: expected qJ=MIN:MAX"))?;
        limits.insert(j.trim().to_string(), range(&format!("--limit {j}"), r)?);
    }
    let workspace = match &a.workspace {
        None => None,
        Some(w) => {
            let parts: Vec<&str> = w.split(',').collect();
            if parts.len() != 3 {
                bail!("--workspace '{w}': expected xmin:xmax,ymin:ymax,zmin:zmax");
            }
            let mut b = [[0.0; 2]; 3];
            for (k, p) in parts.iter().enumerate() {
                b[k] = range(&format!("--workspace {}", ["x", "y", "z"][k]), p)?;
            }
            Some(b)
        }
    };
    let encoder = match &a.encoder {
        None => None,
        Some(e) if e.len() == 3 => Some([e[0], e[1], e[2]]),
        Some(_) => bail!("--encoder: expected x,y,z in mm"),
    };
    let kind = parse_keyword(&a.kind)?;
    let model = a.model.as_deref().map(parse_keyword).transpose()?;
    let objective = a.objective.as_deref().map(parse_keyword).transpose()?;
    Ok(PlanRequest {
        robot: None,
        kind,
        points,
        target_um,
        max_points: a.max_points,
        model,
        calibrate_tool: a.calibrate_tool,
        params: a.params.clone(),
        objective,
        seed: Some(a.seed),
        candidates: a.candidates,
        noise_um: Some(a.noise_um),
        limits: (!limits.is_empty()).then_some(limits),
        workspace,
        encoder,
        curve: a.curve,
    })
}

pub fn plan_cmd(a: &PlanArgs) -> Result<()> {
    let robot = a.robot.load()?;
    let req = request(a)?;
    let prepared = plan::prepare(&req, &robot)?;
    let doc = plan::execute(&prepared, &robot, Control::default())?;
    std::fs::write(&a.out, crate::docs::plan::poses_csv(&doc))
        .with_context(|| format!("cannot write {}", a.out.display()))?;
    for w in &doc.warnings {
        eprintln!("warning: {w}");
    }
    if a.json {
        println!("{}", serde_json::to_string(&doc)?);
    } else {
        print!("{}", crate::docs::render::text::plan(&doc));
    }
    eprintln!(
        "wrote {} ({} poses, q1..q{} in degrees)",
        a.out.display(),
        doc.points,
        robot.joints()
    );
    Ok(())
}
