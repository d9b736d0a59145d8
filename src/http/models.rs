//! `POST /api/models`: every error model of a robot (preset, saved or given whole) for data
//! with a number of targets, with the reason each frozen parameter is frozen. It stores
//! nothing; the GUI's parameter grid shows what this returns (one builder: `calib::params`).

use super::AppState;
use super::error::{ApiError, ApiJson, ApiResult};
use super::model_view::{FrozenParam, ModelView, model_view_placed};
use crate::calib::kinematics::{DEFAULT_HARMONICS, MAX_TARGETS, ParamKind};
use crate::calib::params::ModelKind;
use crate::calib::robots::Robot;
use crate::job::spec::RobotRef;
use axum::Router;
use axum::extract::State;
use axum::routing::post;
use serde::{Deserialize, Serialize};

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ModelsRequest {
    /// A preset's or saved robot's name, or a robot description, as `POST /api/jobs` takes it.
    pub robot: RobotRef,
    /// The targets (reflectors) of the data (a dataset's `targets` list): 1, the default, is
    /// the tool point alone; each further one adds an offset `tool{k}_x..z`.
    #[serde(
        default = "one_target",
        deserialize_with = "crate::job::integral::whole"
    )]
    #[schema(minimum = 1, maximum = 16, default = 1)]
    pub targets: usize,
}

fn one_target() -> usize {
    1
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct ModelsView {
    /// The robot's name (as given, or the preset's or saved robot's).
    pub robot: String,
    pub joints: usize,
    pub targets: usize,
    /// Every parameter of this robot and data, in the order of Table 3.1 (joints, tool,
    /// further targets), then the non-geometric group (compliances `c1..cn`, harmonics
    /// `h{i}_s{k}`, `h{i}_c{k}`, k = 1..2); each model estimates some of them and freezes the
    /// rest (the non-geometric ones always, until a client selects them in `params`).
    pub parameters: Vec<String>,
    /// `dh`, `dh-` and `dh--`, each without and with the tool calibrated.
    pub models: Vec<ModelView>,
}

pub fn router() -> Router<AppState> {
    Router::new().route("/api/models", post(build_models))
}

/// Why a non-geometric parameter is frozen in every model.
const NONGEOMETRIC_REASON: &str = "non-geometric (pose-dependent joint error): frozen unless you select it; it needs data spread over the joint's range";

/// The non-geometric parameters the grid offers, in the geometry's order: the compliances
/// `c1..cn` (deg/kNm), then each joint's harmonics `h{i}_s{k}`, `h{i}_c{k}` (degrees) for
/// `k = 1..DEFAULT_HARMONICS`.
pub fn nongeometric_params(joints: usize) -> Vec<String> {
    let mut out: Vec<String> = (0..joints)
        .map(|i| ParamKind::Compliance(i).name())
        .collect();
    for joint in 0..joints {
        for order in 1..=DEFAULT_HARMONICS {
            for cos in [false, true] {
                out.push(ParamKind::Harmonic { joint, order, cos }.name());
            }
        }
    }
    out
}

/// Every model of `robot` for data with `targets` targets.
pub fn models_for(robot: &Robot, targets: usize) -> ModelsView {
    let mut robot = robot.clone();
    let extra = targets.saturating_sub(1);
    robot.targets.truncate(extra);
    let declared = robot.targets.len() + 1;
    // Where a placed target sits does not change the model, only that it exists.
    robot.targets.resize(extra, [0.0; 3]);
    let mut models = Vec::new();
    for kind in [ModelKind::Dh, ModelKind::DhMinus, ModelKind::DhMinusMinus] {
        for tool in [false, true] {
            models.push(model_view_placed(&robot, kind, tool, declared));
        }
    }
    let n = robot.joints();
    let mut parameters: Vec<String> =
        (0..4 * n + crate::calib::kinematics::TOOL_PARAMS + 3 * extra)
            .map(|i| ParamKind::from_index(i, n).name())
            .collect();
    // The non-geometric group: no model estimates it; a client selects its terms by name.
    let nongeometric = nongeometric_params(n);
    for m in &mut models {
        m.frozen.extend(nongeometric.iter().map(|p| FrozenParam {
            param: p.clone(),
            reason: NONGEOMETRIC_REASON.into(),
        }));
    }
    parameters.extend(nongeometric);
    ModelsView {
        robot: robot.name.clone(),
        joints: n,
        targets: extra + 1,
        parameters,
        models,
    }
}

/// Every error model (DH, DH(-), DH(-)(-), without and with the tool) of a robot, for data
/// with this many targets; stores nothing.
#[utoipa::path(post, path = "/api/models", tag = "robots",
    request_body = ModelsRequest,
    responses((status = 200, body = ModelsView),
        (status = 404, description = "`robot` names no preset or saved robot"),
        (status = 422, description = "the robot description is refused")))]
pub async fn build_models(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<ModelsRequest>,
) -> ApiResult<ApiJson<ModelsView>> {
    if !(1..=MAX_TARGETS).contains(&req.targets) {
        return Err(ApiError::unprocessable(format!(
            "targets: {} is not between 1 and {MAX_TARGETS} (the tool point and up to {} further reflectors)",
            req.targets,
            MAX_TARGETS - 1
        )));
    }
    let robot = super::robots::resolve(&state.pool, Some(&req.robot)).await?;
    Ok(ApiJson(models_for(&robot, req.targets)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::robots::find_preset;

    #[test]
    fn placed_targets_are_estimated_even_with_the_tool_known() {
        let robot = find_preset("HP20D").unwrap();
        let v = models_for(&robot, 3);
        assert_eq!(v.parameters.len(), 4 * 6 + 6 + 6 + 6 + 6 * 4);
        let dh_minus = v
            .models
            .iter()
            .find(|m| m.model == "dh-" && !m.calibrate_tool)
            .unwrap();
        assert!(dh_minus.params.iter().any(|p| p == "tool3_z"));
        assert!(dh_minus.frozen.iter().any(|f| f.param == "tool_x"));
        for m in &v.models {
            assert_eq!(m.params.len() + m.frozen.len(), v.parameters.len());
        }
    }

    #[test]
    fn the_nongeometric_group_is_offered_frozen_by_name() {
        let v = models_for(&find_preset("HP20D").unwrap(), 1);
        let names = nongeometric_params(6);
        assert_eq!(names[..3], ["c1", "c2", "c3"]);
        assert_eq!(names[6..10], ["h1_s1", "h1_c1", "h1_s2", "h1_c2"]);
        assert_eq!(names.len(), 6 + 6 * 2 * DEFAULT_HARMONICS);
        for name in &names {
            let k = ParamKind::parse(name, 6).unwrap();
            assert!(k.is_nongeometric(), "{name}");
            assert!(v.parameters.contains(name), "{name}");
            for m in &v.models {
                assert!(!m.params.contains(name));
                assert!(
                    m.frozen
                        .iter()
                        .any(|f| &f.param == name && f.reason.contains("non-geometric"))
                );
            }
        }
    }

    #[test]
    fn declared_targets_follow_the_tool() {
        let mut robot = find_preset("HP20D").unwrap();
        robot.targets = vec![[10.0, 0.0, 0.0], [0.0, 10.0, 0.0]];
        let v = models_for(&robot, 2);
        assert_eq!(v.targets, 2);
        let known = v
            .models
            .iter()
            .find(|m| m.model == "dh-" && !m.calibrate_tool)
            .unwrap();
        assert!(known.frozen.iter().any(|f| f.param == "tool2_x"));
        assert!(!known.params.iter().any(|p| p.starts_with("tool3")));
    }
}
