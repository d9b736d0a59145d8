//! The HTTP side: one router per resource, merged here with access control and audit
//! (`access`), timeouts, CORS, the help pages (`help`) and static files.

pub mod audit;
pub mod compute;
pub mod datasets;
pub mod error;
pub mod health;
pub mod help;
pub mod job_views;
pub mod jobs;
pub mod metrics;
pub mod middleware;
pub mod model_view;
pub mod models;
pub mod openapi;
pub mod page;
pub mod plans;
pub mod results;
pub mod robots;
pub mod users;

use crate::config::ServeArgs;
use crate::worker::Queue;
use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderName, HeaderValue, Method, StatusCode, header};
use axum::middleware::{Next, from_fn, from_fn_with_state};
use axum::response::Response;
use error::ApiError;
use std::sync::Arc;
use std::time::Duration;
use tower_http::cors::CorsLayer;
use tower_http::services::ServeDir;
use tower_http::timeout::TimeoutLayer;
use tower_http::trace::TraceLayer;

#[derive(Clone)]
pub struct AppState {
    pub pool: crate::db::Db,
    pub config: Arc<ServeArgs>,
    pub queue: Arc<Queue>,
    /// Rendered job views, so that polling costs no database round trip.
    pub job_views: Arc<job_views::JobViews>,
    /// The bounded low-priority pool of the synchronous computations.
    pub compute: Arc<compute::Compute>,
    /// Token lookups of the access check.
    pub auth: Arc<middleware::access::AuthCache>,
    /// The rate limit on failed authentication, per client address.
    pub auth_limit: Arc<middleware::auth_limit::AuthLimiter>,
    /// The HTTP requests `GET /metrics` reports.
    pub http_stats: Arc<metrics::HttpStats>,
}

pub fn app(state: AppState) -> anyhow::Result<Router> {
    let cfg = state.config.clone();
    let timeout = Duration::from_secs(cfg.request_timeout_secs.max(1));
    let api = Router::new()
        .merge(robots::router())
        .merge(models::router())
        .merge(plans::router())
        .merge(datasets::router())
        .merge(jobs::router())
        .merge(results::router())
        .merge(health::router())
        .merge(openapi::router())
        .merge(users::router())
        .merge(audit::router())
        .merge(metrics::router())
        .route("/api/{*rest}", axum::routing::any(api_not_found))
        .layer(DefaultBodyLimit::max(cfg.json_limit))
        .layer(from_fn_with_state(state.clone(), json_limit))
        .layer(TimeoutLayer::with_status_code(
            StatusCode::REQUEST_TIMEOUT,
            timeout,
        ))
        .merge(
            datasets::upload_router(cfg.upload_limit).layer(TimeoutLayer::with_status_code(
                StatusCode::REQUEST_TIMEOUT,
                cfg.upload_timeout(),
            )),
        )
        .layer(from_fn_with_state(state.clone(), middleware::access::guard));
    // The help pages: merged after the access guard and the JSON limits, so they are open like
    // the GUI's files; as routes they come before the static fallback.
    let mut app = api
        .merge(help::router())
        .fallback_service(middleware::protect::guard_static(ServeDir::new(
            &cfg.static_dir,
        )))
        .layer(from_fn_with_state(
            state.clone(),
            middleware::protect::same_origin_writes,
        ))
        .layer(from_fn_with_state(state.clone(), metrics::track))
        .layer(TraceLayer::new_for_http())
        .with_state(state);
    if let Some(origin) = &cfg.cors_origin {
        let origin: HeaderValue = origin
            .parse()
            .map_err(|_| anyhow::anyhow!("--cors-origin '{origin}' is not a valid origin"))?;
        app = app.layer(
            CorsLayer::new()
                .allow_origin(origin)
                .allow_methods([Method::GET, Method::POST, Method::DELETE])
                .allow_headers([header::AUTHORIZATION, header::CONTENT_TYPE])
                .expose_headers([
                    header::LOCATION,
                    header::RETRY_AFTER,
                    HeaderName::from_static(NEXT_CURSOR),
                ]),
        );
    }
    // Outermost, so that CORS preflight answers carry the headers too.
    Ok(app.layer(from_fn(middleware::protect::headers)))
}

/// A body announced larger than `--json-limit` is refused before it is read, naming the cap
/// (a chunked one is cut off by `DefaultBodyLimit` when it gets there).
async fn json_limit(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    refuse_declared_length(
        req.headers(),
        state.config.json_limit,
        "for JSON bodies (--json-limit)",
    )?;
    Ok(next.run(req).await)
}

/// 413 at once for a request whose `Content-Length` is above `limit`, before a byte of its
/// body is read (`which` names the limit in the message).
pub fn refuse_declared_length(
    headers: &axum::http::HeaderMap,
    limit: usize,
    which: &str,
) -> Result<(), ApiError> {
    let len = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok());
    match len {
        Some(n) if n > limit as u64 => Err(ApiError::PayloadTooLarge(format!(
            "the request body has {n} bytes, more than this server's limit of {limit} bytes {which}"
        ))),
        _ => Ok(()),
    }
}

/// The response header of a list page that has a next page: pass it back as `?cursor=`.
pub const NEXT_CURSOR: &str = "next-cursor";

async fn api_not_found(method: Method, uri: axum::http::Uri) -> ApiError {
    ApiError::not_found(format!("no such endpoint: {method} {}", uri.path()))
}

/// Percent-encodes a path segment (for `Location` headers).
pub fn path_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for b in s.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}
