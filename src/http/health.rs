use super::AppState;
use super::error::{ApiError, ApiJson, ApiResult};
use crate::db;
use axum::Router;
use axum::extract::State;
use axum::routing::get;

pub fn router() -> Router<AppState> {
    Router::new().route("/healthz", get(health))
}

#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub struct Health {
    /// "ok".
    pub status: &'static str,
    /// Finished runs whose outcome waits to be written (e.g. the disk is full).
    pub unsaved_results: usize,
}

#[utoipa::path(get, path = "/healthz", tag = "health", security(()),
    responses((status = 200, body = Health)))]
pub async fn health(State(state): State<AppState>) -> ApiResult<ApiJson<Health>> {
    db::ping(&state.pool).await.map_err(ApiError::Db)?;
    Ok(ApiJson(Health {
        status: "ok",
        unsaved_results: crate::worker::unsaved(),
    }))
}
