//! `GET /metrics` in the Prometheus text format (version 0.0.4), for an admin's token or the
//! `--metrics-token`: the jobs by state and kind, their run time and queue wait (from the
//! database, see `db::metrics`), this process's HTTP requests by method, matched route
//! template and status with their latency, the database's size and quota, and the results
//! this process could not yet store.

use super::AppState;
use super::error::ApiError;
use crate::db;
use axum::Router;
use axum::extract::{MatchedPath, Request, State};
use axum::http::{Method, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::time::Instant;

/// Upper bounds (seconds) of the request latency buckets.
const LATENCY_BUCKETS: &[f64] = &[
    0.001, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
];

pub fn router() -> Router<AppState> {
    Router::new().route("/metrics", get(metrics))
}

/// Whether `given` is the `--metrics-token` (compared in constant time).
pub fn is_metrics_token(state: &AppState, given: Option<&str>) -> bool {
    use subtle::ConstantTimeEq;
    match (&state.config.metrics_token, given) {
        (Some(want), Some(got)) => bool::from(want.as_bytes().ct_eq(got.as_bytes())),
        _ => false,
    }
}

/// One latency histogram: a count per bucket (not cumulative), the count and the sum.
#[derive(Default)]
struct Latency {
    buckets: Vec<u64>,
    count: u64,
    sum: f64,
}

/// This server's requests: counts by (method, route, status), latency by (method, route).
#[derive(Default)]
pub struct HttpStats {
    inner: Mutex<HttpInner>,
}

#[derive(Default)]
struct HttpInner {
    requests: BTreeMap<(&'static str, String, u16), u64>,
    latency: BTreeMap<(&'static str, String), Latency>,
}

impl HttpStats {
    fn lock(&self) -> std::sync::MutexGuard<'_, HttpInner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A method as a label; anything unusual is one `OTHER`, so a client cannot grow the series.
fn method_label(m: &Method) -> &'static str {
    match *m {
        Method::GET => "GET",
        Method::POST => "POST",
        Method::DELETE => "DELETE",
        Method::PUT => "PUT",
        Method::PATCH => "PATCH",
        Method::HEAD => "HEAD",
        Method::OPTIONS => "OPTIONS",
        _ => "OTHER",
    }
}

/// The middleware that counts every request under its route template (`/api/jobs/{id}`, never
/// the raw path; `(static)` for the GUI's files and anything no route matched).
pub async fn track(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or_else(|| "(static)".to_owned(), |m| m.as_str().to_owned());
    let method = method_label(req.method());
    let started = Instant::now();
    let resp = next.run(req).await;
    let secs = started.elapsed().as_secs_f64();
    let mut http = state.http_stats.lock();
    *http
        .requests
        .entry((method, route.clone(), resp.status().as_u16()))
        .or_default() += 1;
    let l = http.latency.entry((method, route)).or_default();
    if l.buckets.is_empty() {
        l.buckets = vec![0; LATENCY_BUCKETS.len()];
    }
    if let Some(i) = LATENCY_BUCKETS.iter().position(|b| secs <= *b) {
        l.buckets[i] += 1;
    }
    l.count += 1;
    l.sum += secs;
    resp
}

/// The metrics, for Prometheus (its body is text, not JSON).
#[utoipa::path(get, path = "/metrics", tag = "health",
    responses((status = 200, description = "the metrics in the Prometheus text format (0.0.4); an admin's token or the --metrics-token", content_type = "text/plain", body = String)))]
pub async fn metrics(State(state): State<AppState>) -> Result<Response, ApiError> {
    let mut out = String::new();
    job_metrics(&state.pool, &mut out).await?;
    http_metrics(&state.http_stats, &mut out);
    let used = db::storage::used_bytes(&state.pool)
        .await
        .map_err(ApiError::Db)?;
    gauge(
        &mut out,
        "kincal_db_bytes",
        "Bytes the database holds.",
        used as f64,
    );
    if let Some(max) = state.config.max_db_bytes() {
        gauge(
            &mut out,
            "kincal_db_quota_bytes",
            "The database's limit (--max-db-mb).",
            max as f64,
        );
    }
    gauge(
        &mut out,
        "kincal_unsaved_results",
        "Finished runs of this process whose outcome waits to be written (e.g. a full disk).",
        crate::worker::unsaved() as f64,
    );
    Ok((
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        out,
    )
        .into_response())
}

fn gauge(out: &mut String, name: &str, help: &str, value: f64) {
    let _ = writeln!(
        out,
        "# HELP {name} {help}\n# TYPE {name} gauge\n{name} {value}"
    );
}

async fn job_metrics(pool: &db::Db, out: &mut String) -> Result<(), ApiError> {
    let counts = db::metrics::job_counts(pool).await.map_err(ApiError::Db)?;
    out.push_str("# HELP kincal_jobs Jobs the database holds, by state and kind.\n");
    out.push_str("# TYPE kincal_jobs gauge\n");
    for c in counts {
        let labels = format!("state=\"{}\",kind=\"{}\"", esc(&c.status), esc(&c.kind));
        let _ = writeln!(out, "kincal_jobs{{{labels}}} {}", c.jobs);
    }
    for (span, name, help) in [
        (
            db::metrics::Span::Run,
            "kincal_job_duration_seconds",
            "Run time of the finished jobs the database holds (last attempt), by kind.",
        ),
        (
            db::metrics::Span::Wait,
            "kincal_job_queue_wait_seconds",
            "Time from submission to (last) start of the jobs the database holds, by kind.",
        ),
    ] {
        let hists = db::metrics::job_seconds(pool, span)
            .await
            .map_err(ApiError::Db)?;
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} histogram");
        for h in hists {
            let kind = format!("kind=\"{}\"", esc(&h.kind));
            let cumulative = h.buckets.iter().map(|n| *n as u64);
            histogram(
                out,
                name,
                &kind,
                db::metrics::JOB_BUCKETS,
                cumulative,
                h.count as u64,
                h.sum,
            );
        }
    }
    Ok(())
}

/// The `_bucket`, `_sum` and `_count` lines of one series; `cumulative` per bound.
fn histogram(
    out: &mut String,
    name: &str,
    labels: &str,
    bounds: &[f64],
    cumulative: impl Iterator<Item = u64>,
    count: u64,
    sum: f64,
) {
    for (b, n) in bounds.iter().zip(cumulative) {
        let _ = writeln!(out, "{name}_bucket{{{labels},le=\"{b}\"}} {n}");
    }
    let _ = writeln!(out, "{name}_bucket{{{labels},le=\"+Inf\"}} {count}");
    let _ = writeln!(out, "{name}_sum{{{labels}}} {sum}");
    let _ = writeln!(out, "{name}_count{{{labels}}} {count}");
}

fn http_metrics(stats: &HttpStats, out: &mut String) {
    let http = stats.lock();
    out.push_str("# HELP kincal_http_requests_total HTTP requests this process answered, by method, route template and status.\n");
    out.push_str("# TYPE kincal_http_requests_total counter\n");
    for ((method, route, status), n) in &http.requests {
        let _ = writeln!(
            out,
            "kincal_http_requests_total{{method=\"{method}\",route=\"{}\",status=\"{status}\"}} {n}",
            esc(route)
        );
    }
    let name = "kincal_http_request_duration_seconds";
    let _ = writeln!(
        out,
        "# HELP {name} Latency of this process's HTTP answers (until the headers), by method and route template.\n# TYPE {name} histogram"
    );
    for ((method, route), l) in &http.latency {
        let labels = format!("method=\"{method}\",route=\"{}\"", esc(route));
        let cumulative = l.buckets.iter().scan(0, |acc, n| {
            *acc += n;
            Some(*acc)
        });
        histogram(
            out,
            name,
            &labels,
            LATENCY_BUCKETS,
            cumulative,
            l.count,
            l.sum,
        );
    }
}

/// A label value escaped as the text format wants: backslash, double quote and newline.
fn esc(v: &str) -> String {
    v.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}
