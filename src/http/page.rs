//! Cursor pagination of the lists (`/api/jobs`, `/api/datasets`, `/api/robots`): `?limit=`
//! (default 100, at most 1000) and `?cursor=`. The body stays a bare array, so clients that
//! read one page keep working; a page with more after it carries the cursor of the next one
//! in the `next-cursor` header.

use super::NEXT_CURSOR;
use super::error::{ApiError, ApiJson, ApiResult};
use axum::http::HeaderValue;
use axum::response::{IntoResponse, Response};
use serde::Serialize;

/// Items on a page when `limit` is not given.
pub const DEFAULT_LIMIT: i64 = 100;
/// Most items on a page.
pub const MAX_LIMIT: i64 = 1000;

/// The page size asked for, clamped to 1..=MAX_LIMIT.
pub fn limit(asked: Option<i64>) -> i64 {
    asked.unwrap_or(DEFAULT_LIMIT).clamp(1, MAX_LIMIT)
}

/// An id cursor (the lists by id give the last id of a page).
/// A cursor given is one a list gave, never empty.
pub fn id_cursor(cursor: Option<&str>) -> ApiResult<Option<i64>> {
    match cursor {
        None => Ok(None),
        Some(c) => c
            .parse::<u64>()
            .ok()
            .and_then(|v| i64::try_from(v).ok())
            .map(Some)
            .ok_or_else(|| bad_cursor(c)),
    }
}

/// A public-id cursor (the lists of datasets and jobs give the last id of a page).
pub fn uid_cursor(cursor: Option<&str>) -> ApiResult<Option<String>> {
    match cursor {
        None => Ok(None),
        Some(c) => uuid::Uuid::parse_str(c)
            .map(|u| Some(u.to_string()))
            .map_err(|_| bad_cursor(c)),
    }
}

pub fn bad_cursor(c: &str) -> ApiError {
    let shown: String = c.chars().take(40).collect();
    ApiError::BadRequest(format!(
        "cursor: '{}' is not a cursor this list gave (take it from the next-cursor header)",
        shown.escape_debug()
    ))
}

/// `rows` fetched with `limit + 1`: the first `limit` as the body, and when there were more,
/// the cursor (`key` of the last item shown) in `next-cursor`.
pub fn respond<R, T: Serialize>(
    mut rows: Vec<R>,
    limit: i64,
    key: impl Fn(&R) -> String,
    view: impl FnMut(R) -> T,
) -> Response {
    let limit = usize::try_from(limit).unwrap_or(0);
    let next = (rows.len() > limit).then(|| {
        rows.truncate(limit);
        rows.last().map(&key)
    });
    let body: Vec<T> = rows.into_iter().map(view).collect();
    let mut resp = ApiJson(body).into_response();
    if let Some(Some(c)) = next
        && let Ok(v) = HeaderValue::from_str(&c)
    {
        resp.headers_mut().insert(NEXT_CURSOR, v);
    }
    resp
}
