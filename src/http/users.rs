//! `/api/users` (admins): add, list, rotate and revoke accounts; `/api/me`: who is signed in.

use super::AppState;
use super::error::{ApiError, ApiJson, ApiResult};
use crate::accounts::{self, Identity, Role};
use crate::db;
use axum::extract::{Path, State};
use axum::http::{StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Extension, Router};
use serde::{Deserialize, Serialize};

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/api/me", get(me))
        .route("/api/users", get(list_users).post(add_user))
        .route("/api/users/{name}", get(get_user).delete(revoke_user))
        .route("/api/users/{name}/rotate", post(rotate_user))
}

/// Who the caller is.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Me {
    /// False when the server has no account and no token: everything is open to everyone.
    pub accounts: bool,
    /// The account's name (`(token)` for the bootstrap token; null when accounts are off).
    pub name: Option<String>,
    pub role: Role,
}

#[utoipa::path(get, path = "/api/me", tag = "users",
    responses((status = 200, body = Me), (status = 401)))]
pub async fn me(Extension(who): Extension<Identity>) -> ApiJson<Me> {
    ApiJson(Me {
        accounts: who != Identity::Open,
        name: who.name().map(str::to_owned),
        role: who.role(),
    })
}

#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct UserView {
    pub name: String,
    pub role: Role,
    pub created_at: String,
    /// When the token was last replaced (null: never).
    pub rotated_at: Option<String>,
    /// When the account was revoked (null: active).
    pub revoked_at: Option<String>,
}

impl From<db::users::UserRow> for UserView {
    fn from(u: db::users::UserRow) -> Self {
        UserView {
            role: u.role(),
            name: u.name,
            created_at: u.created_at,
            rotated_at: u.rotated_at,
            revoked_at: u.revoked_at,
        }
    }
}

/// An account with its new token: the only time the token is shown.
#[derive(Debug, Serialize, utoipa::ToSchema)]
pub struct Issued {
    #[serde(flatten)]
    pub user: UserView,
    /// The API token; only its hash is stored, so keep it now.
    pub token: String,
}

#[derive(Debug, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct NewUser {
    /// Letters, digits, `.`, `_`, `-` or `@`, starting with a letter or digit.
    #[schema(
        min_length = 1,
        max_length = 64,
        pattern = "^[A-Za-z0-9][A-Za-z0-9._@-]*$"
    )]
    pub name: String,
    /// viewer, operator or admin (any case).
    #[schema(value_type = crate::accounts::Role)]
    pub role: String,
}

#[utoipa::path(get, path = "/api/users", tag = "users",
    responses((status = 200, body = [UserView]), (status = 401), (status = 403)))]
pub async fn list_users(State(state): State<AppState>) -> ApiResult<ApiJson<Vec<UserView>>> {
    let rows = db::users::list(&state.pool).await?;
    Ok(ApiJson(rows.into_iter().map(UserView::from).collect()))
}

/// An active account; a revoked one is gone (404), though `GET /api/users` still lists it
/// with its `revoked_at` for the record.
#[utoipa::path(get, path = "/api/users/{name}", tag = "users",
    responses((status = 200, body = UserView), (status = 401), (status = 403),
        (status = 404, description = "no account has this name, or it was revoked")))]
pub async fn get_user(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> ApiResult<ApiJson<UserView>> {
    match db::users::get(&state.pool, &name).await? {
        Some(u) if u.revoked_at.is_some() => Err(ApiError::not_found(format!(
            "user '{name}' was revoked; GET /api/users lists it with revoked_at"
        ))),
        Some(u) => Ok(ApiJson(u.into())),
        None => Err(ApiError::not_found(format!("no user named '{name}'"))),
    }
}

#[utoipa::path(post, path = "/api/users", tag = "users", request_body = NewUser,
    responses((status = 201, body = Issued), (status = 401), (status = 403), (status = 409),
        (status = 422)))]
pub async fn add_user(
    State(state): State<AppState>,
    ApiJson(body): ApiJson<NewUser>,
) -> ApiResult<Response> {
    let name =
        accounts::check_name(&body.name).map_err(|e| ApiError::Unprocessable(e.to_string()))?;
    let role: Role = body
        .role
        .parse()
        .map_err(|e| ApiError::Unprocessable(format!("role: {e}")))?;
    let token = accounts::new_token();
    let hash = accounts::token_hash(&token);
    let user = match db::users::add(&state.pool, name, role, &hash).await? {
        db::users::Added::Yes(u) => u,
        db::users::Added::Exists => {
            return Err(ApiError::Conflict(format!(
                "a user named '{name}' exists; rotate its token (POST /api/users/{name}/rotate) \
                 or revoke it first"
            )));
        }
    };
    state.auth.invalidate();
    let location = format!("/api/users/{}", super::path_escape(&user.name));
    let body = Issued {
        user: user.into(),
        token,
    };
    Ok((
        StatusCode::CREATED,
        [(header::LOCATION, location)],
        [(header::CACHE_CONTROL, "no-store")],
        ApiJson(body),
    )
        .into_response())
}

#[utoipa::path(post, path = "/api/users/{name}/rotate", tag = "users",
    responses((status = 200, body = Issued), (status = 401), (status = 403), (status = 404)))]
pub async fn rotate_user(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> ApiResult<Response> {
    let token = accounts::new_token();
    if !db::users::rotate(&state.pool, &name, &accounts::token_hash(&token)).await? {
        return Err(ApiError::not_found(format!(
            "no active user named '{name}'"
        )));
    }
    state.auth.invalidate();
    let user = db::users::get(&state.pool, &name)
        .await?
        .ok_or_else(|| ApiError::not_found(format!("no active user named '{name}'")))?;
    let body = Issued {
        user: user.into(),
        token,
    };
    Ok(([(header::CACHE_CONTROL, "no-store")], ApiJson(body)).into_response())
}

#[utoipa::path(delete, path = "/api/users/{name}", tag = "users",
    responses((status = 204), (status = 401), (status = 403), (status = 404), (status = 409)))]
pub async fn revoke_user(
    State(state): State<AppState>,
    Path(name): Path<String>,
) -> ApiResult<StatusCode> {
    let out = db::users::revoke(&state.pool, &name, false).await?;
    state.auth.invalidate();
    match out {
        db::users::Revoked::Yes => Ok(StatusCode::NO_CONTENT),
        db::users::Revoked::NotFound => Err(ApiError::not_found(format!(
            "no active user named '{name}'"
        ))),
        db::users::Revoked::LastAdmin => Err(ApiError::Conflict(format!(
            "'{name}' is the last active admin; add another admin first (or use `kincal users \
             revoke` on the server)"
        ))),
    }
}
