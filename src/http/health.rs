use super::AppState;
use super::error::{ApiError, ApiJson, ApiResult};
use crate::db;
use axum::Router;
use axum::extract::State;
use axum::routing::get;
use serde_json::{Value, json};

pub fn router() -> Router<AppState> {
    Router::new().route("/healthz", get(health))
}

#[utoipa::path(get, path = "/healthz", tag = "health", responses((status = 200)))]
pub async fn health(State(state): State<AppState>) -> ApiResult<ApiJson<Value>> {
    db::ping(&state.pool).await.map_err(ApiError::Db)?;
    // `unsaved_results`: finished runs whose outcome waits to be written (e.g. disk full).
    Ok(ApiJson(json!({
        "status": "ok",
        "unsaved_results": crate::worker::unsaved(),
    })))
}
