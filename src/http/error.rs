//! One error type for every handler: a JSON body `{"error": ...}` and the right status.

use crate::dataset::DatasetError;
use axum::extract::FromRequest;
use axum::extract::rejection::{JsonRejection, PathRejection, QueryRejection};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde_json::json;

/// Seconds a client is asked to wait before retrying when every compute slot is busy
/// (`ApiError::Busy`).
pub const RETRY_AFTER_SECS: u64 = 1;

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    #[error("{0}")]
    BadRequest(String),
    #[error("{0}")]
    Unprocessable(String),
    #[error("{0}")]
    Csv(DatasetError),
    #[error("{0}")]
    NotFound(String),
    #[error("{0}")]
    Conflict(String),
    #[error("{0}")]
    PayloadTooLarge(String),
    #[error("{0}")]
    UnsupportedMediaType(String),
    #[error("{0}")]
    TooManyRequests(String),
    /// Every synchronous-computation slot is busy: 503 with `Retry-After`.
    #[error("{0}")]
    Busy(String),
    /// No token, or a wrong or revoked one, while accounts are on: 401.
    #[error("{0}")]
    Unauthorized(String),
    /// The caller's role (or ownership) does not allow this: 403.
    #[error("{0}")]
    Forbidden(String),
    /// A storage quota (`--max-datasets`, `--max-db-mb`) refuses new data: 507.
    #[error("{0}")]
    InsufficientStorage(String),
    /// A write from another site's page (`Origin`, `Sec-Fetch-Site`), or on a server without
    /// accounts a request by a name it does not answer to (DNS rebinding): 403.
    #[error("{0}")]
    CrossOrigin(String),
    #[error("database error")]
    Db(#[from] sqlx::Error),
    #[error("internal error")]
    Internal(#[from] anyhow::Error),
}

impl ApiError {
    pub fn status_code(&self) -> StatusCode {
        match self {
            ApiError::BadRequest(_) => StatusCode::BAD_REQUEST,
            ApiError::Unprocessable(_) | ApiError::Csv(_) => StatusCode::UNPROCESSABLE_ENTITY,
            ApiError::NotFound(_) => StatusCode::NOT_FOUND,
            ApiError::Conflict(_) => StatusCode::CONFLICT,
            ApiError::PayloadTooLarge(_) => StatusCode::PAYLOAD_TOO_LARGE,
            ApiError::UnsupportedMediaType(_) => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            ApiError::TooManyRequests(_) => StatusCode::TOO_MANY_REQUESTS,
            ApiError::Busy(_) => StatusCode::SERVICE_UNAVAILABLE,
            ApiError::Unauthorized(_) => StatusCode::UNAUTHORIZED,
            ApiError::Forbidden(_) => StatusCode::FORBIDDEN,
            ApiError::InsufficientStorage(_) => StatusCode::INSUFFICIENT_STORAGE,
            ApiError::CrossOrigin(_) => StatusCode::FORBIDDEN,
            ApiError::Db(e) => match crate::db::fault(e) {
                crate::db::Fault::Full => StatusCode::INSUFFICIENT_STORAGE,
                crate::db::Fault::Unavailable => StatusCode::SERVICE_UNAVAILABLE,
                crate::db::Fault::Other => StatusCode::INTERNAL_SERVER_ERROR,
            },
            ApiError::Internal(_) => StatusCode::INTERNAL_SERVER_ERROR,
        }
    }

    pub fn unprocessable(msg: impl Into<String>) -> Self {
        ApiError::Unprocessable(msg.into())
    }

    pub fn not_found(msg: impl Into<String>) -> Self {
        ApiError::NotFound(msg.into())
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = self.status_code();
        let body = match &self {
            ApiError::Db(e) => {
                tracing::error!(error = %e, "database error");
                let msg = match status {
                    StatusCode::INSUFFICIENT_STORAGE => {
                        "the server's disk is full: nothing was stored. Try again once space \
                         is freed (deleting datasets or finished jobs helps)"
                    }
                    StatusCode::SERVICE_UNAVAILABLE => {
                        "the database is read-only or busy right now: nothing was stored. \
                         Try again after the Retry-After delay"
                    }
                    _ => "database error",
                };
                json!({ "error": msg })
            }
            ApiError::Internal(e) => {
                tracing::error!(error = ?e, "internal error");
                json!({ "error": self.to_string() })
            }
            ApiError::Csv(e) => {
                json!({ "error": self.to_string(), "file": e.file, "line": e.line, "column": e.column })
            }
            _ => json!({ "error": self.to_string() }),
        };
        let mut resp = (status, axum::Json(body)).into_response();
        if status == StatusCode::SERVICE_UNAVAILABLE && matches!(self, ApiError::Db(_)) {
            resp.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from_static("5"));
        }
        if let ApiError::Busy(_) = self {
            resp.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from(RETRY_AFTER_SECS));
        }
        if status == StatusCode::UNAUTHORIZED {
            resp.headers_mut()
                .insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer"));
        }
        resp
    }
}

impl From<JsonRejection> for ApiError {
    fn from(r: JsonRejection) -> Self {
        let msg = r.body_text();
        match r {
            // "Failed to deserialize the JSON body into the target type: robot: ..." says
            // nothing the client needs; the field and the reason are the message.
            JsonRejection::JsonDataError(_) => ApiError::Unprocessable(
                msg.strip_prefix("Failed to deserialize the JSON body into the target type: ")
                    .map(str::to_owned)
                    .unwrap_or(msg),
            ),
            JsonRejection::MissingJsonContentType(_) => ApiError::UnsupportedMediaType(
                "expected a JSON body with 'Content-Type: application/json'".into(),
            ),
            r if r.status() == StatusCode::PAYLOAD_TOO_LARGE => ApiError::PayloadTooLarge(format!(
                "{msg}: the JSON body is larger than this server's limit (--json-limit)"
            )),
            _ => ApiError::BadRequest(msg),
        }
    }
}

impl From<QueryRejection> for ApiError {
    fn from(r: QueryRejection) -> Self {
        ApiError::BadRequest(r.body_text())
    }
}

impl From<PathRejection> for ApiError {
    fn from(r: PathRejection) -> Self {
        ApiError::NotFound(r.body_text())
    }
}

/// `axum::Json` whose rejections are `ApiError`s, so malformed JSON gets the usual error body.
#[derive(Debug, FromRequest)]
#[from_request(via(axum::Json), rejection(ApiError))]
pub struct ApiJson<T>(pub T);

impl<T: serde::Serialize> IntoResponse for ApiJson<T> {
    fn into_response(self) -> Response {
        axum::Json(self.0).into_response()
    }
}

/// Parses a public id (a UUID) from the path, as the lowercase hyphenated text the tables
/// store; anything that is not one names nothing, so 404.
pub fn parse_id(what: &str, raw: &str) -> Result<String, ApiError> {
    uuid::Uuid::parse_str(raw.trim())
        .map(|u| u.to_string())
        .map_err(|_| {
            let shown: String = raw.chars().take(60).collect();
            ApiError::NotFound(format!("no {what} with id '{}'", shown.escape_debug()))
        })
}

pub type ApiResult<T> = Result<T, ApiError>;
