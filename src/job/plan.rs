//! A plan request (the CLI's `kincal plan` flags, the API's `POST /api/plans` body) checked into
//! a `calib::plan::PlanSpec`, and the plan rendered as a document. Millimetres and degrees
//! throughout, except the two micrometre inputs the issue names (`noise_um`, `target_um`).

use crate::calib::objective::Objective;
use crate::calib::params::{Method, ModelKind, build_model, parse_selection};
use crate::calib::plan::{self, Goal, PlanResult, PlanSpec};
use crate::calib::robots::Robot;
use crate::job::spec::RobotRef;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What to plan; every field but `kind` is optional.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// A preset or saved robot's name, or a whole robot description (API only).
    #[schema(value_type = Object)]
    pub robot: Option<RobotRef>,
    /// `3d` (positions, fitted by pair distances or positions) or `1d` (radial distances).
    pub kind: String,
    /// Number of poses; leave out (or `auto` on the CLI) with `target_um` for the fewest
    /// that reach it.
    pub points: Option<usize>,
    /// RMS validation error to reach, micrometres (with `points` left out).
    pub target_um: Option<f64>,
    /// Most poses the target search may take (default 500).
    pub max_points: Option<usize>,
    /// `auto`, `dh`, `dh-` or `dh--` (or give `params`).
    pub model: Option<String>,
    #[serde(default)]
    pub calibrate_tool: bool,
    /// The parameters to estimate, instead of a model.
    pub params: Option<Vec<String>>,
    /// 3D: `distances` (default) or `positions` (the default with `model: auto`).
    pub objective: Option<String>,
    pub seed: Option<u64>,
    /// Candidate poses drawn (default 2000).
    pub candidates: Option<usize>,
    /// Measurement noise, micrometres per axis (3D) or radially (1D); default 20.
    pub noise_um: Option<f64>,
    /// Per-joint limits replacing the robot's, degrees: `{"q2": [-60, 80]}`.
    pub limits: Option<BTreeMap<String, [f64; 2]>>,
    /// Tool-point box in the base frame, mm: `[[xmin, xmax], [ymin, ymax], [zmin, zmax]]`.
    pub workspace: Option<[[f64; 2]; 3]>,
    /// 1D: the encoder location (mm, base frame); proposed when left out.
    pub encoder: Option<[f64; 3]>,
    /// Also predict the error against N (planned and random), for a plot.
    #[serde(default)]
    pub curve: bool,
}

/// One parameter's predicted standard error.
#[derive(Debug, Clone, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ParamView {
    pub name: String,
    /// `mm` or `deg`.
    pub unit: String,
    pub planned: f64,
    pub random: f64,
}

/// A point of the predicted-error-against-N curve.
#[derive(Debug, Clone, Serialize, Deserialize, utoipa::ToSchema)]
pub struct CurveView {
    pub points: usize,
    pub planned_mm: f64,
    pub random_mm: f64,
}

/// The encoder location (1D), mm, and whether the planner proposed it.
#[derive(Debug, Clone, Serialize, Deserialize, utoipa::ToSchema)]
pub struct EncoderView {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub proposed: bool,
}

/// The plan: poses (degrees), predictions (mm, degrees) and what they assume.
#[derive(Debug, Clone, Serialize, Deserialize, utoipa::ToSchema)]
pub struct PlanDoc {
    pub robot: String,
    pub kind: String,
    pub model: String,
    pub objective: String,
    pub points: usize,
    /// Joint values `q1..qn` of each pose, degrees.
    pub poses: Vec<Vec<f64>>,
    /// Nominal tool point of each pose, mm.
    pub tool_points: Vec<[f64; 3]>,
    pub params: Vec<ParamView>,
    /// Predicted RMS position error of the calibrated robot over the workspace (after the best
    /// rigid alignment), mm.
    pub predicted_rms_mm: f64,
    /// The same for random poses in the same limits and box (mean over `random_designs`).
    pub random_rms_mm: f64,
    pub random_designs: usize,
    pub noise_mm: f64,
    pub encoder: Option<EncoderView>,
    pub curve: Vec<CurveView>,
    pub target_mm: Option<f64>,
    pub target_reached: Option<bool>,
    pub min_points: usize,
    pub candidates: usize,
    pub seed: u64,
    /// Joint limits used, degrees.
    pub limits: Vec<[f64; 2]>,
    pub workspace: Option<[[f64; 2]; 3]>,
    /// How the prediction is made, in words.
    pub criterion: String,
    pub warnings: Vec<String>,
}

/// A checked request: the spec and what the document needs to describe it.
#[derive(Debug, Clone)]
pub struct PreparedPlan {
    pub spec: PlanSpec,
    pub model: String,
    pub target_mm: Option<f64>,
    pub warnings: Vec<String>,
}

const DEFAULT_MAX_POINTS: usize = 500;

fn parse_limits(
    robot: &Robot,
    over: Option<&BTreeMap<String, [f64; 2]>>,
    warnings: &mut Vec<String>,
) -> Result<Vec<[f64; 2]>, String> {
    if robot.limits.is_none() {
        warnings.push(format!(
            "robot {} has no joint limits: +-{} deg assumed for every joint not given in limits",
            robot.name,
            plan::DEFAULT_HALF_RANGE_DEG
        ));
    }
    let mut lim = plan::default_limits(robot);
    for (name, [lo, hi]) in over.into_iter().flatten() {
        let j = name
            .trim()
            .strip_prefix('q')
            .and_then(|s| s.parse::<usize>().ok())
            .filter(|j| (1..=robot.joints()).contains(j))
            .ok_or_else(|| {
                format!(
                    "limits: unknown joint '{name}': use q1..q{}",
                    robot.joints()
                )
            })?;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) || lo.abs() > 3600.0 || hi.abs() > 3600.0
        {
            return Err(format!(
                "limits {name}: give min < max in degrees (within +-3600), got {lo}:{hi}"
            ));
        }
        let (lo, hi) = (lo.to_radians(), hi.to_radians());
        if let Some(r) = &robot.limits {
            let [rlo, rhi] = r[j - 1];
            if lo < rlo - 1e-9 || hi > rhi + 1e-9 {
                warnings.push(format!(
                    "limits {name} [{:.1}, {:.1}] deg go beyond robot {}'s own [{:.1}, {:.1}] deg",
                    lo.to_degrees(),
                    hi.to_degrees(),
                    robot.name,
                    rlo.to_degrees(),
                    rhi.to_degrees()
                ));
            }
        }
        lim[j - 1] = [lo, hi];
    }
    Ok(lim)
}

fn check_box(b: &[[f64; 2]; 3]) -> Result<(), String> {
    for (k, [lo, hi]) in b.iter().enumerate() {
        let axis = ["x", "y", "z"][k];
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(format!(
                "workspace {axis}: give min < max in mm, got {lo}:{hi}"
            ));
        }
    }
    Ok(())
}

/// Checks a request for `robot` and turns it into a plan spec.
pub fn prepare(req: &PlanRequest, robot: &Robot) -> Result<PreparedPlan, String> {
    let method = match req.kind.trim().to_ascii_lowercase().as_str() {
        "3d" => Method::ThreeD,
        "1d" => Method::OneD,
        k => return Err(format!("unknown kind '{k}': use 3d or 1d")),
    };
    let auto = req
        .model
        .as_deref()
        .is_some_and(|m| m.trim().eq_ignore_ascii_case("auto"));
    let (selection, model) = match (&req.params, &req.model) {
        (Some(_), Some(_)) => return Err("give either params or model, not both".into()),
        (None, None) => return Err("give model (auto, dh, dh- or dh--) or params".into()),
        (Some(p), None) => (
            parse_selection(p, robot.joints()).map_err(|e| e.to_string())?,
            "params".to_string(),
        ),
        (None, Some(_)) if auto => (
            build_model(robot, ModelKind::DhMinus, true).selection,
            "auto (planned for dh- with the tool)".to_string(),
        ),
        (None, Some(m)) => {
            let kind = ModelKind::parse(m)
                .ok_or_else(|| format!("unknown model '{m}': use auto, dh, dh- or dh--"))?;
            (
                build_model(robot, kind, req.calibrate_tool).selection,
                kind.as_str().to_string(),
            )
        }
    };
    let objective = match (&req.objective, method) {
        (Some(_), Method::OneD) => {
            return Err(
                "objective applies to 3D data; 1D data always fits radial distances".into(),
            );
        }
        (None, Method::OneD) => Objective::Distances,
        (None, Method::ThreeD) if auto => Objective::Positions,
        (None, Method::ThreeD) => Objective::Distances,
        (Some(o), Method::ThreeD) => Objective::parse(o)
            .ok_or_else(|| format!("unknown objective '{o}': use distances or positions"))?,
    };
    let goal = match (req.points, req.target_um) {
        (Some(_), Some(_)) => {
            return Err("give points or target_um (with points auto), not both".into());
        }
        (Some(n), None) => Goal::Points(n),
        (None, Some(t)) => Goal::Target {
            rms_mm: t / 1000.0,
            max_points: req.max_points.unwrap_or(DEFAULT_MAX_POINTS),
        },
        (None, None) => return Err("give points N, or points auto with target_um".into()),
    };
    let mut warnings = Vec::new();
    let limits = parse_limits(robot, req.limits.as_ref(), &mut warnings)?;
    if let Some(b) = &req.workspace {
        check_box(b)?;
    }
    if method == Method::ThreeD && req.encoder.is_some() {
        return Err("encoder applies to 1D plans only".into());
    }
    if let Some(e) = req.encoder
        && e.iter().any(|v| !v.is_finite() || v.abs() > 100_000.0)
    {
        return Err("encoder: give x, y, z in mm (finite, within 100 m)".into());
    }
    let max_goal = match goal {
        Goal::Points(n) => n,
        Goal::Target { max_points, .. } => max_points,
    };
    let candidates = req
        .candidates
        .unwrap_or(plan::DEFAULT_CANDIDATES.max(2 * max_goal));
    let spec = PlanSpec {
        method,
        objective,
        selection,
        goal,
        candidates,
        noise_mm: req.noise_um.unwrap_or(plan::DEFAULT_NOISE_MM * 1000.0) / 1000.0,
        seed: req.seed.unwrap_or(1),
        limits,
        workspace: req.workspace,
        encoder: req.encoder.map(Vector3::from),
        curve: req.curve,
    };
    plan::check(&spec, robot)?;
    Ok(PreparedPlan {
        spec,
        model,
        target_mm: req.target_um.map(|t| t / 1000.0),
        warnings,
    })
}

/// Runs a prepared plan and renders it.
pub fn execute(p: &PreparedPlan, robot: &Robot) -> Result<PlanDoc, String> {
    let r = plan::plan(robot, &p.spec)?;
    Ok(render(p, robot, &r))
}

/// The plan and its poses as CSV (`q1..qn` in degrees, as `kincal plan --out` writes them):
/// the body of `POST /api/plans` and the result of a plan job.
#[derive(Debug, Serialize, Deserialize, utoipa::ToSchema)]
pub struct PlanResponse {
    pub plan: PlanDoc,
    pub csv: String,
}

impl PlanResponse {
    pub fn new(plan: PlanDoc) -> Self {
        let csv = poses_csv(&plan);
        PlanResponse { plan, csv }
    }
}

/// `execute`, followed and stopped by `watch` (a plan job).
pub fn execute_watched(
    p: &PreparedPlan,
    robot: &Robot,
    watch: &plan::Watch,
) -> Result<PlanDoc, String> {
    let r = plan::plan_watched(robot, &p.spec, watch)?;
    Ok(render(p, robot, &r))
}

/// A plan's size: points (for a target, the most points tried) times candidates.
pub fn work(p: &PreparedPlan) -> usize {
    let points = match p.spec.goal {
        plan::Goal::Points(n) => n,
        plan::Goal::Target { max_points, .. } => max_points,
    };
    points.saturating_mul(p.spec.candidates)
}

fn criterion_text(p: &PreparedPlan) -> String {
    let model = match (p.spec.method, p.spec.objective) {
        (Method::OneD, _) => "sigma^2 H^-1 of the radial fit (encoder estimated)",
        (Method::ThreeD, Objective::Positions) => {
            "sigma^2 H^-1 of the positions fit (device frame estimated)"
        }
        (Method::ThreeD, Objective::Distances) => {
            "the pair-distance fit's sandwich sigma^2 H^-1 (J^T B)(J^T B)^T H^-1 (poses chosen by the positions information)"
        }
    };
    format!(
        "I-optimal: mean squared position error over {} validation poses in the same limits and box, after the best rigid alignment, from {model}, linearised at the nominal robot",
        plan::VALIDATION_POSES
    )
}

fn render(p: &PreparedPlan, robot: &Robot, r: &PlanResult) -> PlanDoc {
    let n = robot.joints();
    let mut warnings = p.warnings.clone();
    if r.target_reached == Some(false) {
        warnings.push(format!(
            "the target is not reached within {} poses: the plan holds the most poses tried",
            r.points
        ));
    }
    PlanDoc {
        robot: robot.name.clone(),
        kind: p.spec.method.as_str().to_string(),
        model: p.model.clone(),
        objective: p.spec.objective.as_str().to_string(),
        points: r.points,
        poses: r
            .q
            .chunks_exact(n)
            .map(|c| c.iter().map(|v| v.to_degrees()).collect())
            .collect(),
        tool_points: r.tool_points.iter().map(|t| [t.x, t.y, t.z]).collect(),
        params: r
            .params
            .iter()
            .map(|x| ParamView {
                name: x.name.clone(),
                unit: x.unit.to_string(),
                planned: x.planned,
                random: x.random,
            })
            .collect(),
        predicted_rms_mm: r.predicted_rms_mm,
        random_rms_mm: r.random_rms_mm,
        random_designs: r.random_designs,
        noise_mm: p.spec.noise_mm,
        encoder: r.encoder.map(|e| EncoderView {
            x: e.x,
            y: e.y,
            z: e.z,
            proposed: r.encoder_proposed,
        }),
        curve: r
            .curve
            .iter()
            .map(|c| CurveView {
                points: c.points,
                planned_mm: c.planned_mm,
                random_mm: c.random_mm,
            })
            .collect(),
        target_mm: p.target_mm,
        target_reached: r.target_reached,
        min_points: r.min_points,
        candidates: r.candidates,
        seed: p.spec.seed,
        limits: p
            .spec
            .limits
            .iter()
            .map(|l| l.map(|v| (v.to_degrees() * 1e9).round() / 1e9))
            .collect(),
        workspace: p.spec.workspace,
        criterion: criterion_text(p),
        warnings,
    }
}

/// The poses as CSV: `q1..qn` in degrees, one pose a line.
pub fn poses_csv(doc: &PlanDoc) -> String {
    let n = doc.poses.first().map_or(0, Vec::len);
    let mut out: String = (1..=n)
        .map(|j| format!("q{j}"))
        .collect::<Vec<_>>()
        .join(",");
    out.push('\n');
    for q in &doc.poses {
        let row: Vec<String> = q.iter().map(|v| format!("{v:.6}")).collect();
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}

/// The plan as text for the CLI.
pub fn text(doc: &PlanDoc) -> String {
    let um = |mm: f64| mm * 1000.0;
    let mut s = format!(
        "plan for {} ({}, model {}, objective {}): {} poses from {} candidates (seed {})\n",
        doc.robot, doc.kind, doc.model, doc.objective, doc.points, doc.candidates, doc.seed
    );
    s += &format!(
        "noise {:.1} um ({}); criterion: {}\n",
        um(doc.noise_mm),
        if doc.kind == "3d" {
            "per axis"
        } else {
            "radial"
        },
        doc.criterion
    );
    s += &format!(
        "predicted validation error (RMS): planned {:.1} um, random poses {:.1} um (mean of {} random designs), ratio {:.2}\n",
        um(doc.predicted_rms_mm),
        um(doc.random_rms_mm),
        doc.random_designs,
        doc.predicted_rms_mm / doc.random_rms_mm
    );
    if let Some(t) = doc.target_mm {
        s += &format!(
            "target {:.1} um: {} with {} poses (at least {} are needed for the unknowns)\n",
            um(t),
            if doc.target_reached == Some(true) {
                "reached"
            } else {
                "NOT reached"
            },
            doc.points,
            doc.min_points
        );
    }
    if let Some(e) = &doc.encoder {
        s += &format!(
            "encoder at x {:.0} y {:.0} z {:.0} mm (base frame){}\n",
            e.x,
            e.y,
            e.z,
            if e.proposed { ", proposed" } else { ", given" }
        );
    }
    s += "predicted standard errors   planned      random\n";
    for p in &doc.params {
        s += &format!(
            "  {:<12} {:>12.5} {:>11.5} {}\n",
            p.name, p.planned, p.random, p.unit
        );
    }
    if !doc.curve.is_empty() {
        s += "predicted error against N (um)\n      N  planned   random\n";
        for c in &doc.curve {
            s += &format!(
                "  {:>5} {:>8.1} {:>8.1}\n",
                c.points,
                um(c.planned_mm),
                um(c.random_mm)
            );
        }
    }
    s
}
