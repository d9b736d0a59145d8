//! `POST /api/plans`: which poses to measure (`kincal plan` over HTTP). Plans are computed
//! synchronously on the bounded low-priority pool (`compute`); a plan larger than
//! `SYNC_PLAN_WORK` (points times candidates) is refused with 422 naming the limit: the
//! CLI plans any size.

use super::AppState;
use super::error::{ApiError, ApiJson, ApiResult};
use super::robots::resolve;
use crate::calib::plan::Goal;
use crate::planning::{self, PlanDoc, PlanRequest};
use axum::Router;
use axum::extract::State;
use axum::routing::post;
use serde::Serialize;

/// Largest `points x candidates` (for a target: the most points tried) planned in a request.
pub const SYNC_PLAN_WORK: usize = 400_000;

/// The plan and its poses as CSV (`q1..qn` in degrees, as `kincal plan --out` writes them).
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct PlanResponse {
    pub plan: PlanDoc,
    pub csv: String,
}

pub fn router() -> Router<AppState> {
    Router::new().route("/api/plans", post(create_plan))
}

#[utoipa::path(post, path = "/api/plans", tag = "plans", request_body = PlanRequest,
    responses((status = 200, description = "the planned poses and the predicted errors", body = PlanResponse),
        (status = 422, description = "a bad request, or a plan above the synchronous limit"), (status = 503)))]
pub async fn create_plan(
    State(state): State<AppState>,
    ApiJson(req): ApiJson<PlanRequest>,
) -> ApiResult<ApiJson<PlanResponse>> {
    let robot = resolve(&state.pool, req.robot.as_ref()).await?;
    let prepared = planning::prepare(&req, &robot).map_err(ApiError::unprocessable)?;
    let points = match prepared.spec.goal {
        Goal::Points(n) => n,
        Goal::Target { max_points, .. } => max_points,
    };
    let work = points.saturating_mul(prepared.spec.candidates);
    if work > SYNC_PLAN_WORK {
        return Err(ApiError::unprocessable(format!(
            "this plan is too large for a request: points ({points}) x candidates ({}) = {work}, above this server's limit of {SYNC_PLAN_WORK}; use fewer candidates or points (or max_points), or the CLI (kincal plan), which has no limit",
            prepared.spec.candidates
        )));
    }
    let doc = state
        .compute
        .run("plan", move |_cancel| planning::execute(&prepared, &robot))
        .await?
        .map_err(ApiError::unprocessable)?;
    let csv = planning::poses_csv(&doc);
    Ok(ApiJson(PlanResponse { plan: doc, csv }))
}
