//! `/api/robots`: the presets and saved custom DH robots, with their model selections.

use super::AppState;
use super::error::{ApiError, ApiJson, ApiResult};
use crate::calib::params::{ModelKind, build_model};
use crate::calib::robots::{Robot, RobotSpec, find_preset, presets};
use crate::db;
use crate::run::RobotRef;
use axum::Router;
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use serde::Serialize;
use sqlx::SqlitePool;

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct RobotSummary {
    pub name: String,
    /// "preset" or "saved".
    pub source: &'static str,
    pub joints: usize,
}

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

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct RobotView {
    pub name: String,
    pub source: &'static str,
    pub joints: usize,
    #[schema(value_type = Object)]
    pub spec: RobotSpec,
    pub models: Vec<ModelView>,
}

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/robots", get(list_robots).post(create_robot))
        .route("/api/robots/{name}", get(get_robot).delete(delete_robot))
}

fn view(robot: &Robot, source: &'static str) -> RobotView {
    let mut models = Vec::new();
    for kind in [ModelKind::DhMinus, ModelKind::DhMinusMinus] {
        for tool in [false, true] {
            let m = build_model(robot, kind, tool);
            models.push(ModelView {
                model: kind.as_str(),
                calibrate_tool: tool,
                params: m.selection.names(),
                frozen: m
                    .frozen
                    .iter()
                    .map(|(k, r)| FrozenParam {
                        param: k.name(),
                        reason: r.clone(),
                    })
                    .collect(),
            });
        }
    }
    RobotView {
        name: robot.name.clone(),
        source,
        joints: robot.joints(),
        spec: robot.to_spec(),
        models,
    }
}

fn saved_robot(row: &db::robots::RobotRow) -> ApiResult<Robot> {
    let spec: RobotSpec = serde_json::from_str(&row.spec)
        .map_err(|e| anyhow::anyhow!("stored robot '{}' is unreadable: {e}", row.name))?;
    spec.to_robot()
        .map_err(|e| anyhow::anyhow!("stored robot '{}' is invalid: {e}", row.name).into())
}

/// Finds a robot by name: presets first, then saved robots, ignoring letter case.
pub async fn find_robot(pool: &SqlitePool, name: &str) -> ApiResult<Option<(Robot, &'static str)>> {
    if let Some(r) = find_preset(name) {
        return Ok(Some((r, "preset")));
    }
    match db::robots::get(pool, name).await? {
        Some(row) => Ok(Some((saved_robot(&row)?, "saved"))),
        None => Ok(None),
    }
}

/// Resolves a job's `robot` (a name or a full description) to a robot; 422 if it names nothing.
pub async fn resolve(pool: &SqlitePool, r: Option<&RobotRef>) -> ApiResult<Robot> {
    let Some(r) = r else {
        return Err(ApiError::unprocessable(
            "missing field `robot`: a preset or saved robot's name, or a robot description object",
        ));
    };
    match r {
        RobotRef::Spec(spec) => spec
            .to_robot()
            .map_err(|e| ApiError::unprocessable(format!("robot: {e}"))),
        RobotRef::Name(name) => match find_robot(pool, name).await? {
            Some((robot, _)) => Ok(robot),
            None => Err(ApiError::unprocessable(format!(
                "unknown robot '{name}'; GET /api/robots lists the presets and saved robots, \
                 or pass a robot description object"
            ))),
        },
    }
}

#[utoipa::path(get, path = "/api/robots", tag = "robots",
    responses((status = 200, body = [RobotSummary])))]
pub async fn list_robots(State(state): State<AppState>) -> ApiResult<ApiJson<Vec<RobotSummary>>> {
    let mut out: Vec<RobotSummary> = presets()
        .iter()
        .map(|r| RobotSummary {
            name: r.name.clone(),
            source: "preset",
            joints: r.joints(),
        })
        .collect();
    for row in db::robots::list(&state.pool).await? {
        let robot = saved_robot(&row)?;
        let joints = robot.joints();
        out.push(RobotSummary {
            name: robot.name,
            source: "saved",
            joints,
        });
    }
    Ok(ApiJson(out))
}

#[utoipa::path(get, path = "/api/robots/{name}", tag = "robots",
    responses((status = 200, body = RobotView), (status = 404)))]
pub async fn get_robot(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> ApiResult<ApiJson<RobotView>> {
    match find_robot(&state.pool, &name).await? {
        Some((robot, source)) => Ok(ApiJson(view(&robot, source))),
        None => Err(ApiError::not_found(format!("no robot named '{name}'"))),
    }
}

#[utoipa::path(post, path = "/api/robots", tag = "robots",
    request_body(content = Object, description = "a robot description: name, joints [{d,a,alpha,theta}], tool, pulses_per_rev"),
    responses((status = 201, body = RobotView), (status = 409), (status = 422)))]
pub async fn create_robot(
    State(state): State<AppState>,
    ApiJson(spec): ApiJson<RobotSpec>,
) -> ApiResult<Response> {
    let mut robot = spec.to_robot().map_err(ApiError::Unprocessable)?;
    robot.name = robot.name.trim().to_owned();
    if find_preset(&robot.name).is_some() {
        return Err(ApiError::Conflict(format!(
            "'{}' is a preset's name; choose another name",
            robot.name
        )));
    }
    let json = serde_json::to_string(&robot.to_spec()).map_err(anyhow::Error::from)?;
    if !db::robots::insert(&state.pool, &robot.name, &json).await? {
        return Err(ApiError::Conflict(format!(
            "a robot named '{}' is already saved",
            robot.name
        )));
    }
    let location = format!("/api/robots/{}", super::path_escape(&robot.name));
    let body = view(&robot, "saved");
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        ApiJson(body),
    )
        .into_response())
}

#[utoipa::path(delete, path = "/api/robots/{name}", tag = "robots",
    responses((status = 204), (status = 404), (status = 409)))]
pub async fn delete_robot(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> ApiResult<StatusCode> {
    if find_preset(&name).is_some() {
        return Err(ApiError::Conflict(format!(
            "'{name}' is a preset and cannot be deleted"
        )));
    }
    if db::robots::delete(&state.pool, &name).await? {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::not_found(format!(
            "no saved robot named '{name}'"
        )))
    }
}
