//! `POST /api/plans`: which poses to measure (`kincal plan` over HTTP). A plan up to
//! `SYNC_PLAN_WORK` (points times candidates) is computed at once on the bounded low-priority
//! pool (`compute`) and answered with 200; a larger one is queued as a plan job (202 and the
//! job's `Location`), which the workers run like a calibration (lease, cancel, time limit,
//! progress). Queuing a job is a write: it needs the operator role and is audited as
//! `plan.create`; a plan answered at once stores nothing and is a read.

use super::AppState;
use super::error::{ApiError, ApiJson, ApiResult};
use super::jobs::Submitted;
use super::middleware::access::AuditAs;
use super::robots::resolve;
use crate::accounts::{Identity, Role};
use crate::calib::solve::Control;
use crate::db::{self, jobs::JobKind};
use crate::job::plan::{self, PlanRequest};
use axum::extract::State;

use axum::response::{IntoResponse, Response};
use axum::routing::post;
use axum::{Extension, Router};

/// Largest `points x candidates` (for a target: the most points tried) planned at once; a
/// larger plan runs as a job.
pub const SYNC_PLAN_WORK: usize = 400_000;

pub use crate::docs::plan::PlanResponse;

pub fn router() -> Router<AppState> {
    Router::new().route("/api/plans", post(create_plan))
}

#[utoipa::path(post, path = "/api/plans", tag = "plans", request_body = PlanRequest,
    responses((status = 200, description = "the planned poses and the predicted errors", body = PlanResponse),
        (status = 202, description = "a plan above the synchronous limit, queued as a job: poll the job at Location; its result is a PlanResponse", body = Submitted),
        (status = 403, description = "a plan that must be queued, asked by a viewer"),
        (status = 404, description = "`robot` names no preset or saved robot"),
        (status = 422, description = "a field is wrong for this robot (a parameter it has not, a limit for a joint it has not, `points` too few for the model), or `params` with `model`"),
        (status = 429), (status = 503)))]
pub async fn create_plan(
    State(state): State<AppState>,
    Extension(who): Extension<Identity>,
    ApiJson(req): ApiJson<PlanRequest>,
) -> ApiResult<Response> {
    let robot = resolve(&state.pool, req.robot.as_ref()).await?;
    let prepared =
        plan::prepare(&req, &robot).map_err(|e| ApiError::unprocessable(e.to_string()))?;
    let work = plan::work(&prepared);
    if work > SYNC_PLAN_WORK {
        return queue_plan(&state, &who, &req, &robot, work).await;
    }
    let doc = state
        .compute
        .run(&who, "plan", move |cancel| {
            plan::execute(&prepared, &robot, Control::new(Some(cancel), None))
        })
        .await?
        .map_err(|e| ApiError::unprocessable(e.to_string()))?;
    Ok(ApiJson(PlanResponse::new(doc)).into_response())
}

/// Queues a plan too large to answer at once as a plan job (202, `Location` the job).
async fn queue_plan(
    state: &AppState,
    who: &Identity,
    req: &PlanRequest,
    robot: &crate::calib::robots::Robot,
    work: usize,
) -> ApiResult<Response> {
    let audited = |mut resp: Response| {
        resp.extensions_mut().insert(AuditAs("plan.create"));
        resp
    };
    if who.role() < Role::Operator {
        let name = who.name().unwrap_or("anonymous");
        let e = ApiError::Forbidden(format!(
            "this plan (points x candidates = {work}, above {SYNC_PLAN_WORK}) runs as a job, and queuing a job needs the operator role; '{name}' is a {} (plan fewer points or candidates, or ask an operator)",
            who.role()
        ));
        return Ok(audited(e.into_response()));
    }
    let request_json = serde_json::to_string(req).map_err(anyhow::Error::from)?;
    let robot_json = serde_json::to_string(&robot.to_spec()).map_err(anyhow::Error::from)?;
    let new = db::jobs::NewJob {
        kind: JobKind::Plan,
        dataset_id: None,
        validation_dataset_id: None,
        request: &request_json,
        robot: &robot_json,
        seed: req.seed.unwrap_or(1) as i64,
        owner: who.name(),
    };
    let resp = super::jobs::enqueue(state, new)
        .await
        .unwrap_or_else(IntoResponse::into_response);
    Ok(audited(resp))
}
