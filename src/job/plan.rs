//! A plan request (the CLI's `kincal plan` flags, the API's `POST /api/plans` body) checked into
//! a `calib::plan::PlanSpec`, and run into a plan document (`docs::plan`). Millimetres and
//! degrees throughout, except the two micrometre inputs the issue names (`noise_um`,
//! `target_um`).

use crate::calib::objective::Objective;
use crate::calib::params::{Method, ModelKind, Selection, build_model, parse_selection};
use crate::calib::plan::{self, Goal, PlanResult, PlanSpec};
use crate::calib::robots::Robot;
use crate::calib::solve::Control;
use crate::calib::{Error, refuse};
use crate::docs::build::{PlanContext, plan_doc};
use crate::docs::plan::PlanDoc;
use crate::job::spec::{ModelChoice, RobotRef};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// What to plan; every field but `kind` is optional.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// A preset or saved robot's name, or a whole robot description (API only).
    #[schema(value_type = Object)]
    pub robot: Option<RobotRef>,
    /// `3d` (positions, fitted by pair distances or positions) or `1d` (radial distances).
    pub kind: Method,
    /// Number of poses; leave out (or `auto` on the CLI) with `target_um` for the fewest
    /// that reach it.
    #[serde(default, deserialize_with = "crate::job::integral::option")]
    pub points: Option<usize>,
    /// RMS validation error to reach, micrometres (with `points` left out).
    pub target_um: Option<f64>,
    /// Most poses the target search may take (default 500).
    #[serde(default, deserialize_with = "crate::job::integral::option")]
    pub max_points: Option<usize>,
    /// `auto`, `dh`, `dh-` or `dh--` (or give `params`).
    pub model: Option<ModelChoice>,
    #[serde(default)]
    pub calibrate_tool: bool,
    /// The parameters to estimate, instead of a model.
    pub params: Option<Vec<String>>,
    /// 3D: `distances` (default) or `positions` (the default with `model: auto`).
    pub objective: Option<Objective>,
    #[serde(default, deserialize_with = "crate::job::integral::option")]
    pub seed: Option<u64>,
    /// Candidate poses drawn (default 2000).
    #[serde(default, deserialize_with = "crate::job::integral::option")]
    pub candidates: Option<usize>,
    /// Measurement noise, micrometres per axis (3D) or radially (1D); default 20.
    pub noise_um: Option<f64>,
    /// Per-joint limits replacing the robot's, degrees: `{"q2": [-60, 80]}`.
    pub limits: Option<BTreeMap<String, [f64; 2]>>,
    /// Tool-point box in the base frame, mm: `[[xmin, xmax], [ymin, ymax], [zmin, zmax]]`.
    pub workspace: Option<[[f64; 2]; 3]>,
    /// 1D: the encoder location (mm, base frame); proposed when left out.
    #[schema(min_items = 3, max_items = 3)]
    pub encoder: Option<[f64; 3]>,
    /// Also predict the error against N (planned and random), for a plot.
    #[serde(default)]
    pub curve: bool,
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
) -> Result<Vec<[f64; 2]>, Error> {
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
                refuse(format!(
                    "limits: unknown joint '{name}': use q1..q{}",
                    robot.joints()
                ))
            })?;
        if !(lo.is_finite() && hi.is_finite() && lo < hi) || lo.abs() > 3600.0 || hi.abs() > 3600.0
        {
            return Err(refuse(format!(
                "limits {name}: give min < max in degrees (within +-3600), got {lo}:{hi}"
            )));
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

fn check_box(b: &[[f64; 2]; 3]) -> Result<(), Error> {
    for (k, [lo, hi]) in b.iter().enumerate() {
        let axis = ["x", "y", "z"][k];
        if !(lo.is_finite() && hi.is_finite() && lo < hi) {
            return Err(refuse(format!(
                "workspace {axis}: give min < max in mm, got {lo}:{hi}"
            )));
        }
    }
    Ok(())
}

/// Checks a request for `robot` and turns it into a plan spec.
pub fn prepare(req: &PlanRequest, robot: &Robot) -> Result<PreparedPlan, Error> {
    let method = req.kind;
    let auto = req.model == Some(ModelChoice::Auto);
    let (selection, model) = selection(req, robot)?;
    let objective = objective(req, method, auto)?;
    let goal = goal(req)?;
    let mut warnings = Vec::new();
    let limits = parse_limits(robot, req.limits.as_ref(), &mut warnings)?;
    if let Some(b) = &req.workspace {
        check_box(b)?;
    }
    if method == Method::ThreeD && req.encoder.is_some() {
        return Err(refuse("encoder applies to 1D plans only"));
    }
    if let Some(e) = req.encoder
        && e.iter().any(|v| !v.is_finite() || v.abs() > 100_000.0)
    {
        return Err(refuse("encoder: give x, y, z in mm (finite, within 100 m)"));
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

/// The parameters to plan for (given, or a model's) and the model's name for the document.
fn selection(req: &PlanRequest, robot: &Robot) -> Result<(Selection, String), Error> {
    match (&req.params, &req.model) {
        (Some(_), Some(_)) => Err(refuse("give either params or model, not both")),
        (None, None) => Err(refuse("give model (auto, dh, dh- or dh--) or params")),
        (Some(p), None) => Ok((
            parse_selection(p, robot.joints()).map_err(|e| refuse(e.to_string()))?,
            "params".to_string(),
        )),
        (None, Some(ModelChoice::Auto)) => Ok((
            build_model(robot, ModelKind::DhMinus, true).selection,
            "auto (planned for dh- with the tool)".to_string(),
        )),
        (None, Some(ModelChoice::Kind(kind))) => Ok((
            build_model(robot, *kind, req.calibrate_tool).selection,
            kind.as_str().to_string(),
        )),
    }
}

/// The objective the plan predicts for: 1D data fit radial distances; 3D the one asked for,
/// else positions with `model: auto` and distances without.
fn objective(req: &PlanRequest, method: Method, auto: bool) -> Result<Objective, Error> {
    match (&req.objective, method) {
        (Some(_), Method::OneD) => Err(refuse(
            "objective applies to 3D data; 1D data always fits radial distances",
        )),
        (None, Method::OneD) => Ok(Objective::Distances),
        (None, Method::ThreeD) if auto => Ok(Objective::Positions),
        (None, Method::ThreeD) => Ok(Objective::Distances),
        (Some(o), Method::ThreeD) => Ok(*o),
    }
}

/// A number of points, or the fewest that reach `target_um`.
fn goal(req: &PlanRequest) -> Result<Goal, Error> {
    match (req.points, req.target_um) {
        (Some(_), Some(_)) => Err(refuse(
            "give points or target_um (with points auto), not both",
        )),
        (Some(n), None) => Ok(Goal::Points(n)),
        (None, Some(t)) => Ok(Goal::Target {
            rms_mm: t / 1000.0,
            max_points: req.max_points.unwrap_or(DEFAULT_MAX_POINTS),
        }),
        (None, None) => Err(refuse("give points N, or points auto with target_um")),
    }
}

/// Runs a prepared plan and renders it, telling `control`'s progress the share done and
/// stopping once it says so.
pub fn execute(p: &PreparedPlan, robot: &Robot, control: Control<'_>) -> Result<PlanDoc, Error> {
    let r = plan::plan(robot, &p.spec, control)?;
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

/// The document of a plan's result.
fn render(p: &PreparedPlan, robot: &Robot, r: &PlanResult) -> PlanDoc {
    let context = PlanContext {
        robot,
        spec: &p.spec,
        model: &p.model,
        target_mm: p.target_mm,
        warnings: &p.warnings,
    };
    plan_doc(&context, r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn a_request_is_stored_as_before_and_read_from_any_spelling() {
        let body = json!({"robot": "HP20D", "kind": " 3D", "points": 30, "model": "DH(-)",
                          "objective": "Positions"});
        let req: PlanRequest = serde_json::from_value(body).unwrap();
        assert_eq!(req.kind, Method::ThreeD);
        assert_eq!(req.model, Some(ModelChoice::Kind(ModelKind::DhMinus)));
        assert_eq!(req.objective, Some(Objective::Positions));
        // The JSON a plan job stores: the String fields' bytes for the canonical words.
        assert_eq!(
            serde_json::to_string(&req).unwrap(),
            r#"{"robot":"HP20D","kind":"3d","points":30,"target_um":null,"max_points":null,"model":"dh-","calibrate_tool":false,"params":null,"objective":"positions","seed":null,"candidates":null,"noise_um":null,"limits":null,"workspace":null,"encoder":null,"curve":false}"#
        );
    }

    #[test]
    fn a_wrong_keyword_is_refused_with_the_words_to_use() {
        for (field, word, message) in [
            ("kind", "2d", "unknown kind '2d': use 3d or 1d"),
            (
                "model",
                "dh3",
                "unknown model 'dh3': use auto, dh, dh- or dh--",
            ),
            (
                "objective",
                "angles",
                "unknown objective 'angles': use distances or positions",
            ),
        ] {
            let mut body = json!({"robot": "HP20D", "kind": "3d", "points": 30, "model": "dh"});
            body[field] = json!(word);
            let e = serde_json::from_value::<PlanRequest>(body).unwrap_err();
            assert!(e.to_string().contains(message), "{field}: {e}");
        }
    }
}
