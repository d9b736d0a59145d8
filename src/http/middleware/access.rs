//! Who may do what, and the record of what was done.
//!
//! One middleware around every `/api` route: it finds who is asking (a user's token, the
//! bootstrap `--token`, or nobody when accounts are off), checks the route's rule (the table
//! in [`rule`]), and appends every write, allowed or refused, to the audit log. Ownership (an
//! operator may cancel or delete only its own work) is checked by the handlers, which get the
//! caller as an `Extension<Identity>`.

use super::auth_limit::Verdict;
use crate::accounts::{Identity, Role, token_hash};
use crate::db;
use crate::http::AppState;
use crate::http::error::ApiError;
use axum::body::Body;
use axum::extract::{ConnectInfo, MatchedPath, Request, State};
use axum::http::{HeaderValue, Method, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};
use subtle::ConstantTimeEq;

/// What a route needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    /// Open to anyone (`/healthz`, `/api/openapi.json`).
    Open,
    /// At least this role (when accounts are on).
    Role(Role),
}

/// A route's rule: what it needs, and for a write, the action name it is audited under.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rule {
    pub need: Need,
    pub action: Option<&'static str>,
}

const fn rule_of(role: Role, action: Option<&'static str>) -> Rule {
    Rule {
        need: Need::Role(role),
        action,
    }
}

/// The access table, by method and route template. Reads need a viewer; computations that
/// store nothing (`/correct`, `/predict`, `/validate`, `/api/plans`, `/api/models`) are reads too. A write no row names
/// (an unknown route, a method a route does not take) needs a viewer and is audited as `other`.
pub fn rule(method: &Method, route: &str) -> Rule {
    use Role::{Admin, Operator, Viewer};
    let write = !matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS);
    match (write, method.as_str(), route) {
        (_, _, "/healthz" | "/api/openapi.json") | (false, _, "/api/report.css") => Rule {
            need: Need::Open,
            action: None,
        },
        (false, _, r) if r.starts_with("/api/users") || r == "/api/audit" || r == "/metrics" => {
            rule_of(Admin, None)
        }
        (false, _, _) => rule_of(Viewer, None),
        (true, "POST", "/api/datasets") => rule_of(Operator, Some("dataset.create")),
        (true, "DELETE", "/api/datasets/{id}") => rule_of(Operator, Some("dataset.delete")),
        (true, "POST", "/api/jobs") => rule_of(Operator, Some("job.create")),
        (true, "POST", "/api/jobs/{id}/cancel") => rule_of(Operator, Some("job.cancel")),
        (true, "DELETE", "/api/jobs/{id}") => rule_of(Operator, Some("job.delete")),
        (
            true,
            "POST",
            "/api/jobs/{id}/correct"
            | "/api/jobs/{id}/predict"
            | "/api/jobs/{id}/validate"
            | "/api/plans"
            | "/api/models",
        ) => rule_of(Viewer, None),
        (true, "POST", "/api/robots") => rule_of(Admin, Some("robot.create")),
        (true, "DELETE", "/api/robots/{name}") => rule_of(Admin, Some("robot.delete")),
        (true, "POST", "/api/users") => rule_of(Admin, Some("user.create")),
        (true, "POST", "/api/users/{name}/rotate") => rule_of(Admin, Some("user.rotate")),
        (true, "DELETE", "/api/users/{name}") => rule_of(Admin, Some("user.revoke")),
        (true, _, _) => rule_of(Viewer, Some("other")),
    }
}

/// How long a token's lookup (and "are accounts on?") is reused. Changes made through the API
/// take effect at once (they clear the cache); a `kincal users` command run beside a live
/// server takes effect within this time.
const CACHE_TTL: Duration = Duration::from_secs(1);
/// Most token lookups kept (a flood of made-up tokens cannot grow the cache past it).
const CACHE_CAP: usize = 4096;

/// Token lookups, keyed by the token's hash (no token is kept in memory).
#[derive(Default)]
pub struct AuthCache {
    inner: Mutex<CacheInner>,
}

/// An active account's name and role (none: no active account has the token).
type Holder = Option<(String, Role)>;

#[derive(Default)]
struct CacheInner {
    accounts_on: Option<(bool, Instant)>,
    tokens: HashMap<[u8; 32], (Holder, Instant)>,
}

impl AuthCache {
    /// Forgets everything (after an account was added, rotated or revoked).
    pub fn invalidate(&self) {
        let mut c = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        *c = CacheInner::default();
    }

    async fn accounts_on(&self, pool: &crate::db::Db) -> Result<bool, ApiError> {
        let now = Instant::now();
        {
            let c = self.inner.lock().unwrap_or_else(|e| e.into_inner());
            if let Some((on, at)) = c.accounts_on
                && now.duration_since(at) < CACHE_TTL
            {
                return Ok(on);
            }
        }
        let on = db::users::any_active(pool).await?;
        let mut c = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        c.accounts_on = Some((on, now));
        Ok(on)
    }

    async fn user(
        &self,
        pool: &crate::db::Db,
        token: &str,
    ) -> Result<Option<(String, Role)>, ApiError> {
        let hash = token_hash(token);
        let now = Instant::now();
        {
            let c = self.inner.lock().unwrap_or_else(|e| e.into_inner());
            if let Some((who, at)) = c.tokens.get(&hash)
                && now.duration_since(*at) < CACHE_TTL
            {
                return Ok(who.clone());
            }
        }
        let who = db::users::by_token(pool, &hash)
            .await?
            .map(|u| (u.name.clone(), u.role()));
        let mut c = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        if c.tokens.len() >= CACHE_CAP {
            c.tokens.clear();
        }
        c.tokens.insert(hash, (who.clone(), now));
        Ok(who)
    }
}

/// `GET /metrics` with the `--metrics-token`: let through without an account.
fn scraper(state: &AppState, route: &str, req: &Request) -> bool {
    route == "/metrics" && crate::http::metrics::is_metrics_token(state, bearer(req).as_deref())
}

fn bearer(req: &Request) -> Option<String> {
    let v = req.headers().get(header::AUTHORIZATION)?.to_str().ok()?;
    let (scheme, token) = v.split_once(' ')?;
    scheme
        .eq_ignore_ascii_case("bearer")
        .then(|| token.trim().to_owned())
        .filter(|t| !t.is_empty())
}

/// Who is asking; a 401 when accounts are on and the token is missing, wrong or revoked.
async fn identify(state: &AppState, given: Option<String>) -> Result<Identity, ApiError> {
    let bootstrap = state
        .config
        .token
        .as_deref()
        .filter(|t| !t.trim().is_empty());
    if bootstrap.is_none() && !state.auth.accounts_on(&state.pool).await? {
        return Ok(Identity::Open);
    }
    let Some(given) = given else {
        return Err(ApiError::Unauthorized(
            "this server has accounts: send 'Authorization: Bearer <token>' (an admin issues \
             tokens with `kincal users add NAME --role ROLE` or POST /api/users)"
                .into(),
        ));
    };
    if let Some(t) = bootstrap
        && bool::from(given.as_bytes().ct_eq(t.as_bytes()))
    {
        return Ok(Identity::Bootstrap);
    }
    match state.auth.user(&state.pool, &given).await? {
        Some((name, role)) => Ok(Identity::User { name, role }),
        None => Err(ApiError::Unauthorized(
            "the token is wrong, rotated or revoked; sign in with a current one".into(),
        )),
    }
}

/// Refuses a caller whose role is below the route's.
fn authorize(who: &Identity, need: Need, method: &Method, path: &str) -> Result<(), ApiError> {
    let Need::Role(role) = need else {
        return Ok(());
    };
    if who.role() >= role {
        return Ok(());
    }
    let name = who.name().unwrap_or("anonymous");
    Err(ApiError::Forbidden(format!(
        "{method} {path} needs the {role} role; '{name}' is a {}",
        who.role()
    )))
}

/// Refuses an operator who cancels or deletes what someone else made (`what`: "job 12").
pub fn check_owner(who: &Identity, what: &str, owner: Option<&str>) -> Result<(), ApiError> {
    check_owner_to(who, what, owner, "cancel or delete only its own work")
}

/// Like [`check_owner`], for `may`, what an operator may do only to its own things.
pub fn check_owner_to(
    who: &Identity,
    what: &str,
    owner: Option<&str>,
    may: &str,
) -> Result<(), ApiError> {
    if who.may_change(owner) {
        return Ok(());
    }
    let whose = owner.map_or(
        "nobody (it was made while accounts were off)".to_owned(),
        |o| format!("'{o}'"),
    );
    Err(ApiError::Forbidden(format!(
        "{what} belongs to {whose}; an {} may {may} (ask its owner or an admin)",
        who.role()
    )))
}

/// The middleware: identify, authorize, run, audit.
pub async fn guard(State(state): State<AppState>, mut req: Request, next: Next) -> Response {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map(|m| m.as_str().to_owned())
        .unwrap_or_else(|| req.uri().path().to_owned());
    let method = req.method().clone();
    let rule = rule(&method, &route);
    if rule.need == Need::Open || scraper(&state, &route, &req) {
        return next.run(req).await;
    }
    // Every guarded request gets an entry; it is appended when the route is a write, or when
    // the response says the request became one (`AuditAs`).
    let mut entry = db::audit::Entry {
        action: rule.action.unwrap_or_default().to_owned(),
        method: method.to_string(),
        path: req.uri().path().to_owned(),
        remote: req
            .extensions()
            .get::<ConnectInfo<SocketAddr>>()
            .map(|c| c.0.to_string()),
        forwarded: req
            .headers()
            .get("x-forwarded-for")
            .and_then(|v| v.to_str().ok())
            .map(|v| v.chars().take(200).collect()),
        resource: resource_of(&route, req.uri().path()),
        ..Default::default()
    };
    let who = identify(&state, bearer(&req)).await;
    let peer = req
        .extensions()
        .get::<ConnectInfo<SocketAddr>>()
        .map(|c| c.0.ip());
    let who = match (who, peer) {
        (Err(ApiError::Unauthorized(msg)), Some(ip)) => {
            match state.auth_limit.failed(ip, Instant::now()) {
                Verdict::Allow => Err(ApiError::Unauthorized(msg)),
                Verdict::BurstStarts { retry_after_secs } => {
                    entry.action = "auth.limited".into();
                    let resp = limited(retry_after_secs);
                    return audit(&state.pool, entry, resp).await;
                }
                Verdict::Limited { retry_after_secs } => return limited(retry_after_secs),
            }
        }
        (who, _) => who,
    };
    let cors = state.config.cors_origin.as_deref();
    let decided = who.and_then(|who| {
        entry.actor = who.name().map(str::to_owned);
        entry.role = (who != Identity::Open).then(|| who.role().to_string());
        // A cross-site write is refused whoever sends it (see `protect::same_origin_writes`).
        super::protect::check_origin(&req, cors)?;
        if who == Identity::Open {
            super::protect::check_host(req.headers(), &state.config.public_hosts)?;
        }
        authorize(&who, rule.need, &method, req.uri().path()).map(|()| who)
    });
    let resp = match decided {
        Ok(who) => {
            req.extensions_mut().insert(who);
            next.run(req).await
        }
        Err(e) => e.into_response(),
    };
    let action = rule
        .action
        .or_else(|| resp.extensions().get::<AuditAs>().map(|a| a.0));
    match action {
        Some(action) => {
            entry.action = action.to_owned();
            audit(&state.pool, entry, resp).await
        }
        None => resp,
    }
}

/// The answer to a client past its allowance of failed authentications.
fn limited(retry_after_secs: u64) -> Response {
    let mut resp = ApiError::TooManyRequests(format!(
        "too many failed authentications from this address; try again in {retry_after_secs} s \
         with a valid token (--auth-failures-per-minute)"
    ))
    .into_response();
    resp.headers_mut()
        .insert(header::RETRY_AFTER, HeaderValue::from(retry_after_secs));
    resp
}

/// Marks the response of a read route whose request became a write (a plan too large to answer
/// at once, queued as a job), with the action it is audited under.
#[derive(Debug, Clone, Copy)]
pub struct AuditAs(pub &'static str);

/// "job 12" from `/api/jobs/{id}/cancel` and `/api/jobs/12/cancel`: the kind from the route,
/// the id from the path.
fn resource_of(route: &str, path: &str) -> Option<String> {
    let kind = match route.split('/').nth(2)? {
        "datasets" => "dataset",
        "jobs" => "job",
        "robots" => "robot",
        "users" => "user",
        _ => return None,
    };
    let id = path.split('/').nth(3).filter(|s| !s.is_empty())?;
    let id = super::protect::percent_decode(id);
    Some(format!("{kind} {}", String::from_utf8_lossy(&id)))
}

/// Largest error body read back for the audit's `detail`.
const DETAIL_BODY_CAP: usize = 64 * 1024;

/// Completes the entry from the response (status, a created resource's id, the error) and
/// appends it; the response goes out unchanged.
async fn audit(pool: &crate::db::Db, mut e: db::audit::Entry, resp: Response) -> Response {
    let status = resp.status();
    e.status = i64::from(status.as_u16());
    e.outcome = db::audit::outcome(status.as_u16()).to_owned();
    // A create names its new resource in `Location` (`/api/jobs/12`).
    if let Some(loc) = resp
        .headers()
        .get(header::LOCATION)
        .and_then(|v| v.to_str().ok())
        && let Some(r) = resource_of(loc, loc)
    {
        e.resource = Some(r);
    }
    let resp = if status.is_success() {
        resp
    } else {
        let (parts, body) = resp.into_parts();
        match axum::body::to_bytes(body, DETAIL_BODY_CAP).await {
            Ok(bytes) => {
                e.detail = serde_json::from_slice::<serde_json::Value>(&bytes)
                    .ok()
                    .and_then(|v| v.get("error")?.as_str().map(str::to_owned))
                    .or_else(|| Some(String::from_utf8_lossy(&bytes).chars().take(500).collect()))
                    .filter(|d| !d.is_empty());
                Response::from_parts(parts, Body::from(bytes))
            }
            Err(_) => Response::from_parts(parts, Body::empty()),
        }
    };
    if let Err(err) = db::audit::append(pool, &e).await {
        tracing::error!(error = %err, action = %e.action, path = %e.path, status = e.status,
            "could not append to the audit log");
    }
    resp
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_names_every_write() {
        let post = Method::POST;
        assert_eq!(rule(&post, "/api/jobs").action, Some("job.create"));
        assert_eq!(rule(&post, "/api/jobs").need, Need::Role(Role::Operator));
        assert_eq!(
            rule(&Method::GET, "/api/users").need,
            Need::Role(Role::Admin)
        );
        assert_eq!(
            rule(&Method::GET, "/api/audit").need,
            Need::Role(Role::Admin)
        );
        assert_eq!(
            rule(&Method::GET, "/api/jobs/{id}").need,
            Need::Role(Role::Viewer)
        );
        assert_eq!(rule(&Method::GET, "/healthz").need, Need::Open);
        assert_eq!(rule(&Method::GET, "/api/report.css").need, Need::Open);
        assert_eq!(
            rule(&Method::POST, "/api/report.css").need,
            Need::Role(Role::Viewer)
        );
        assert_eq!(rule(&Method::PUT, "/api/{*rest}").action, Some("other"));
        assert_eq!(rule(&post, "/api/jobs/{id}/correct").action, None);
        assert_eq!(rule(&post, "/api/jobs/{id}/predict").action, None);
        assert_eq!(rule(&post, "/api/models").need, Need::Role(Role::Viewer));
        assert_eq!(rule(&post, "/api/models").action, None);
    }

    #[test]
    fn resources_are_named_from_the_path() {
        assert_eq!(
            resource_of("/api/jobs/{id}/cancel", "/api/jobs/12/cancel").as_deref(),
            Some("job 12")
        );
        assert_eq!(
            resource_of("/api/robots/{name}", "/api/robots/My%20Arm").as_deref(),
            Some("robot My Arm")
        );
        assert_eq!(resource_of("/api/jobs", "/api/jobs"), None);
    }
}
