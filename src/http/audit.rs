//! `GET /api/audit` (admins): the audit log, newest first, filtered and paginated. There is no
//! route that changes or removes an entry.

use super::AppState;
use super::error::{ApiError, ApiResult};
use super::page;
use crate::db;
use axum::Router;
use axum::extract::{Query, State};
use axum::response::Response;
use axum::routing::get;
use serde::Deserialize;

pub fn router() -> Router<AppState> {
    Router::new().route("/api/audit", get(list_audit))
}

#[derive(Debug, Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
#[serde(deny_unknown_fields)]
pub struct AuditQuery {
    /// Only this actor's entries (a user's name, or `(token)`).
    pub actor: Option<String>,
    /// Only this action (`job.create`), or every action on a kind (`job`).
    pub action: Option<String>,
    /// ok, refused, rejected or error.
    #[param(schema_with = super::openapi::params::outcome)]
    pub outcome: Option<String>,
    /// Entries at or after this time: a date (`2026-12-13`, UTC) or an RFC 3339 time.
    #[param(schema_with = super::openapi::params::time_filter)]
    pub since: Option<String>,
    /// Entries before this time.
    #[param(schema_with = super::openapi::params::time_filter)]
    pub until: Option<String>,
    /// At most this many (default 100, at most 1000).
    pub limit: Option<i64>,
    #[param(schema_with = super::openapi::params::id_cursor)]
    pub cursor: Option<String>,
}

#[utoipa::path(get, path = "/api/audit", tag = "audit", params(AuditQuery),
    responses((status = 200, body = [db::audit::Entry],
        headers(("next-cursor" = String, description = "the cursor of the next page, when there is one"))),
        (status = 400), (status = 401), (status = 403)))]
pub async fn list_audit(
    State(state): State<AppState>,
    q: Result<Query<AuditQuery>, axum::extract::rejection::QueryRejection>,
) -> ApiResult<Response> {
    let Query(q) = q?;
    let bad = |e: db::audit::FilterError| ApiError::BadRequest(e.to_string());
    let limit = page::limit(q.limit);
    let filter = db::audit::Filter {
        actor: q.actor.filter(|a| !a.trim().is_empty()),
        action: q.action.filter(|a| !a.trim().is_empty()),
        outcome: db::audit::check_outcome(q.outcome).map_err(bad)?,
        since: db::audit::check_time("since", q.since).map_err(bad)?,
        until: db::audit::check_time("until", q.until).map_err(bad)?,
        before: page::id_cursor(q.cursor.as_deref())?,
    };
    let rows = db::audit::list(&state.pool, &filter, limit + 1).await?;
    Ok(page::respond(rows, limit, |e| e.id.to_string(), |e| e))
}
