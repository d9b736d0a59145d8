//! One error model of a robot as the API shows it (`GET /api/robots/{name}` and
//! `POST /api/models`): the parameters it estimates and why each other one is frozen.

use crate::calib::kinematics::ParamKind;
use crate::calib::params::{ModelKind, build_model};
use crate::calib::robots::Robot;
use serde::Serialize;

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct FrozenParam {
    pub param: String,
    pub reason: String,
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct ModelView {
    /// "dh-" or "dh--".
    pub model: &'static str,
    pub calibrate_tool: bool,
    pub params: Vec<String>,
    pub frozen: Vec<FrozenParam>,
}

/// The model of `kind` for `robot`, as the API shows it.
pub fn model_view(robot: &Robot, kind: ModelKind, calibrate_tool: bool) -> ModelView {
    model_view_placed(robot, kind, calibrate_tool, robot.targets.len() + 1)
}

/// As `model_view`, for data with `targets` targets of which only the first
/// `robot.targets.len() + 1` have an offset in the robot: the others are placed from the
/// data when a job runs, so they are estimates and always estimated (as `run::prepare` does).
pub(super) fn model_view_placed(
    robot: &Robot,
    kind: ModelKind,
    calibrate_tool: bool,
    declared: usize,
) -> ModelView {
    let m = build_model(robot, kind, calibrate_tool);
    let placed = |k: &ParamKind| matches!(k, ParamKind::Target(t, _) if *t >= declared);
    let mut params = m.selection.names();
    let mut frozen = Vec::new();
    for (k, reason) in &m.frozen {
        if placed(k) {
            params.push(k.name());
        } else {
            frozen.push(FrozenParam {
                param: k.name(),
                reason: reason.clone(),
            });
        }
    }
    ModelView {
        model: kind.as_str(),
        calibrate_tool,
        params,
        frozen,
    }
}
