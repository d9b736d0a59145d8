//! `/api/robots`: the presets and saved custom DH robots, with their model selections.

use super::AppState;
use super::error::{ApiError, ApiJson, ApiResult};
use super::model_view::{ModelView, model_view};
use crate::accounts::Identity;
use crate::calib::params::ModelKind;
use crate::calib::robots::{Robot, RobotSpec, find_preset, presets};
use crate::db;
use crate::job::spec::RobotRef;
use axum::extract::{Path, Query, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Extension, Router};
use serde::{Deserialize, Serialize};

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct RobotSummary {
    pub name: String,
    /// "preset" or "saved".
    pub source: &'static str,
    pub joints: usize,
    /// Who saved it (null for presets, and for robots saved while accounts were off).
    pub owner: Option<String>,
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct RobotView {
    pub name: String,
    pub source: &'static str,
    pub joints: usize,
    /// Who saved it (null for presets, and for robots saved while accounts were off).
    pub owner: Option<String>,
    #[schema(value_type = Object)]
    pub spec: RobotSpec,
    pub models: Vec<ModelView>,
}

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/robots", get(list_robots).post(create_robot))
        .route("/api/robots/{name}", get(get_robot).delete(delete_robot))
}

fn view(robot: &Robot, source: &'static str, owner: Option<String>) -> RobotView {
    let mut models = Vec::new();
    for kind in [ModelKind::DhMinus, ModelKind::DhMinusMinus] {
        for tool in [false, true] {
            models.push(model_view(robot, kind, tool));
        }
    }
    RobotView {
        name: robot.name.clone(),
        source,
        joints: robot.joints(),
        owner,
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

/// A robot found by name, where it came from, and who saved it.
pub struct Found {
    pub robot: Robot,
    pub source: &'static str,
    pub owner: Option<String>,
}

/// Finds a robot by name: presets first, then saved robots, ignoring letter case.
pub async fn find_robot(pool: &crate::db::Db, name: &str) -> ApiResult<Option<Found>> {
    if let Some(robot) = find_preset(name) {
        return Ok(Some(Found {
            robot,
            source: "preset",
            owner: None,
        }));
    }
    match db::robots::get(pool, name).await? {
        Some(row) => Ok(Some(Found {
            robot: saved_robot(&row)?,
            source: "saved",
            owner: row.owner,
        })),
        None => Ok(None),
    }
}

/// Resolves a job's `robot` (a name or a full description) to a robot; 404 if it names no
/// robot, 422 if the description is refused.
pub async fn resolve(pool: &crate::db::Db, r: Option<&RobotRef>) -> ApiResult<Robot> {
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
            Some(found) => Ok(found.robot),
            None => Err(ApiError::not_found(format!(
                "unknown robot '{name}'; GET /api/robots lists the presets and saved robots, \
                 or pass a robot description object"
            ))),
        },
    }
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct PageQuery {
    /// Only the robots this user saved (presets have no owner).
    pub owner: Option<String>,
    /// At most this many (default 100, at most 1000).
    pub limit: Option<i64>,
    #[param(schema_with = super::openapi::params::hex_cursor)]
    pub cursor: Option<String>,
}

/// A robot list's cursor: the last name shown, hex-encoded (names need not be ASCII).
fn name_cursor(name: &str) -> String {
    name.bytes().map(|b| format!("{b:02x}")).collect()
}

fn parse_name_cursor(c: &str) -> ApiResult<String> {
    let bytes: Option<Vec<u8>> = (!c.is_empty() && c.len().is_multiple_of(2))
        .then(|| {
            (0..c.len())
                .step_by(2)
                .map(|i| c.get(i..i + 2).and_then(|h| u8::from_str_radix(h, 16).ok()))
                .collect()
        })
        .flatten();
    // Any bytes name a place in the order of names; those that are not UTF-8 are read lossily.
    bytes
        .map(|b| String::from_utf8_lossy(&b).into_owned())
        .ok_or_else(|| super::page::bad_cursor(c))
}

/// The presets (in their fixed order), then the saved robots by name.
#[utoipa::path(get, path = "/api/robots", tag = "robots", params(PageQuery),
    responses((status = 200, body = [RobotSummary],
        headers(("next-cursor" = String, description = "the cursor of the next page, when there is one"))),
        (status = 400)))]
pub async fn list_robots(
    State(state): State<AppState>,
    q: Result<Query<PageQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let Query(q) = q?;
    let limit = super::page::limit(q.limit);
    let after = match q.cursor.as_deref() {
        Some(c) => Some(parse_name_cursor(c)?),
        None => None,
    };
    let owner = q.owner.as_deref().map(str::trim).filter(|o| !o.is_empty());
    let presets = if owner.is_some() {
        Vec::new()
    } else {
        presets()
    };
    // A cursor naming a preset continues after it; any other continues among the saved ones.
    let (first_preset, saved_after) = match &after {
        None => (0, None),
        Some(name) => match presets.iter().position(|r| r.name == *name) {
            Some(i) => (i + 1, None),
            None => (presets.len(), Some(name.as_str())),
        },
    };
    let mut out: Vec<RobotSummary> = presets[first_preset..]
        .iter()
        .map(|r| RobotSummary {
            name: r.name.clone(),
            source: "preset",
            joints: r.joints(),
            owner: None,
        })
        .take(limit as usize + 1)
        .collect();
    let wanted = (limit + 1 - out.len() as i64).max(0);
    if wanted > 0 {
        for row in db::robots::list_page(&state.pool, owner, saved_after, wanted).await? {
            let robot = saved_robot(&row)?;
            let joints = robot.joints();
            out.push(RobotSummary {
                name: robot.name,
                source: "saved",
                joints,
                owner: row.owner,
            });
        }
    }
    Ok(super::page::respond(
        out,
        limit,
        |r| name_cursor(&r.name),
        |r| r,
    ))
}

#[utoipa::path(get, path = "/api/robots/{name}", tag = "robots",
    responses((status = 200, body = RobotView), (status = 404)))]
pub async fn get_robot(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> ApiResult<ApiJson<RobotView>> {
    match find_robot(&state.pool, &name).await? {
        Some(f) => Ok(ApiJson(view(&f.robot, f.source, f.owner))),
        None => Err(ApiError::not_found(format!("no robot named '{name}'"))),
    }
}

#[utoipa::path(post, path = "/api/robots", tag = "robots",
    request_body(content = RobotSpec, description = "a robot description: name, joints [{d,a,alpha,theta}] (mm, degrees), tool, targets, pulses_per_rev, limits"),
    responses((status = 201, body = RobotView,
        headers(("location" = String, description = "/api/robots/{name}"))),
        (status = 409, description = "a preset's or a saved robot's name"), (status = 422)))]
pub async fn create_robot(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    ApiJson(spec): ApiJson<RobotSpec>,
) -> ApiResult<Response> {
    let mut robot = spec
        .to_robot()
        .map_err(|e| ApiError::Unprocessable(e.to_string()))?;
    robot.name = robot.name.trim().to_owned();
    if find_preset(&robot.name).is_some() {
        return Err(ApiError::Conflict(format!(
            "'{}' is a preset's name; choose another name",
            robot.name
        )));
    }
    let json = serde_json::to_string(&robot.to_spec()).map_err(anyhow::Error::from)?;
    if !db::robots::insert(&state.pool, &robot.name, &json, who.name()).await? {
        return Err(ApiError::Conflict(format!(
            "a robot named '{}' is already saved",
            robot.name
        )));
    }
    let location = format!("/api/robots/{}", super::path_escape(&robot.name));
    let body = view(&robot, "saved", who.name().map(str::to_owned));
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        ApiJson(body),
    )
        .into_response())
}

#[utoipa::path(delete, path = "/api/robots/{name}", tag = "robots",
    responses((status = 204, description = "deleted"), (status = 404), (status = 409, description = "a preset cannot be deleted")))]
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
