//! Browser protections. Every response carries a strict Content-Security-Policy (no inline
//! script or style anywhere), `nosniff` and `no-referrer`; the static directory never serves
//! dotfiles or database files; and a write sent by another site's page is refused, by its
//! `Origin` (or, without one, `Sec-Fetch-Site`), so that a token-less server on loopback cannot
//! be driven by a cross-site form post or fetch.

use crate::http::AppState;
use crate::http::error::ApiError;
use axum::Router;
use axum::extract::{Request, State};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use tower_http::services::ServeDir;

macro_rules! csp {
    () => {
        "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; \
         object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
    };
}

/// The policy on every response. `data:` images for the page's empty favicon.
pub const CSP: &str = csp!();

/// The headers [`headers`] sets, for responses written outside the router (the connection cap).
pub const RAW_HEADERS: &str = concat!(
    "content-security-policy: ",
    csp!(),
    "\r\nx-content-type-options: nosniff\r\nreferrer-policy: no-referrer\r\n"
);

/// Adds the CSP, `X-Content-Type-Options: nosniff` and `Referrer-Policy: no-referrer`.
pub async fn headers(req: Request, next: Next) -> Response {
    let mut resp = next.run(req).await;
    let h = resp.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("no-referrer"),
    );
    resp
}

/// The static file service behind [`hide_private`].
pub fn guard_static(files: ServeDir) -> Router {
    Router::new()
        .fallback_service(files)
        .layer(middleware::from_fn(hide_private))
}

/// In front of the static directory: a dotfile (any segment starting with `.`) or a database
/// file is answered 404, as a missing file is, whether it exists or not.
pub async fn hide_private(req: Request, next: Next) -> Response {
    if is_private(req.uri().path()) {
        return StatusCode::NOT_FOUND.into_response();
    }
    next.run(req).await
}

/// Whether a request path names a dotfile or a database file, after percent-decoding (which is
/// what the static file service does before it looks on disk).
pub fn is_private(path: &str) -> bool {
    let decoded = percent_decode(path);
    let decoded = String::from_utf8_lossy(&decoded);
    decoded
        .split(['/', '\\'])
        .any(|seg| seg.starts_with('.') || is_database(seg))
}

fn is_database(name: &str) -> bool {
    let name = name.to_ascii_lowercase();
    [".db", ".db-wal", ".db-shm", ".db-journal"]
        .iter()
        .any(|ext| name.ends_with(ext))
        || name.contains(".sqlite")
}

pub(crate) fn percent_decode(s: &str) -> Vec<u8> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        if b[i] == b'%'
            && let (Some(h), Some(l)) = (
                b.get(i + 1).and_then(|c| hex(*c)),
                b.get(i + 2).and_then(|c| hex(*c)),
            )
        {
            out.push((h * 16 + l) as u8);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    out
}

/// `Content-Disposition: attachment` for a download named after `name` (a dataset's name, say):
/// `filename=` ASCII-only (other characters become `_`), `filename*=` the UTF-8 name; both end
/// in `.{ext}`. An empty name gives `fallback`.
pub fn attachment(name: &str, fallback: &str, ext: &str) -> HeaderValue {
    let clean: String = name
        .chars()
        .filter(|&c| !crate::dataset::text::is_hidden(c))
        .map(|c| if matches!(c, '/' | '\\') { '_' } else { c })
        .collect();
    let clean = clean.trim().trim_start_matches('.');
    let suffix = format!(".{ext}");
    let stem = clean.strip_suffix(suffix.as_str()).unwrap_or(clean);
    let stem: String = if stem.trim().is_empty() {
        fallback.into()
    } else {
        stem.chars().take(100).collect()
    };
    let ascii: String = stem
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.+()".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    let value = format!(
        "attachment; filename=\"{ascii}{suffix}\"; filename*=UTF-8''{}{suffix}",
        crate::http::path_escape(&stem)
    );
    HeaderValue::from_str(&value).unwrap_or(HeaderValue::from_static("attachment"))
}

/// Refuses a write (any method but GET, HEAD, OPTIONS) whose `Origin` is neither this server's
/// own (the request's `Host`) nor `--cors-origin`; without an `Origin`, refuses one marked
/// `Sec-Fetch-Site: cross-site`. No `Origin` and no `Sec-Fetch-Site` (curl, scripts): allowed.
pub async fn same_origin_writes(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Result<Response, ApiError> {
    // The `/api` routes check it in `access::guard`, so that a refusal is audited.
    if !req.uri().path().starts_with("/api/") {
        check_origin(&req, state.config.cors_origin.as_deref())?;
    }
    Ok(next.run(req).await)
}

/// The check of `same_origin_writes` for one request (reads always pass).
pub fn check_origin(req: &Request, cors: Option<&str>) -> Result<(), ApiError> {
    let m = req.method();
    if m == Method::GET || m == Method::HEAD || m == Method::OPTIONS {
        return Ok(());
    }
    check_write(
        req.method(),
        req.headers(),
        req.uri().authority().map(|a| a.as_str()),
        cors,
    )
}

fn check_write(
    method: &Method,
    headers: &HeaderMap,
    authority: Option<&str>,
    cors: Option<&str>,
) -> Result<(), ApiError> {
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .or(authority);
    match headers.get(header::ORIGIN) {
        Some(raw) => {
            let origin = raw.to_str().unwrap_or("");
            if allowed_origin(origin, host, cors) {
                return Ok(());
            }
            let own = host.map_or("(no Host header)".to_string(), |h| format!("'{h}'"));
            let cors = cors.map_or(String::new(), |c| format!(" or from '{c}' (--cors-origin)"));
            Err(ApiError::CrossOrigin(format!(
                "refused a {method} sent by a page from another site (Origin '{origin}'): this \
                 server accepts writes from its own pages (host {own}){cors}, or from clients \
                 that send no Origin"
            )))
        }
        None => {
            let site = headers
                .get("sec-fetch-site")
                .and_then(|v| v.to_str().ok())
                .unwrap_or("");
            if site.eq_ignore_ascii_case("cross-site") {
                Err(ApiError::CrossOrigin(format!(
                    "refused a {method} sent by a page from another site (Sec-Fetch-Site: \
                     cross-site, no Origin): this server accepts writes from its own pages only"
                )))
            } else {
                Ok(())
            }
        }
    }
}

/// `Origin` is this server's (its host and port are the request's `Host`, the port defaulting by
/// the origin's scheme) or equals `--cors-origin` (ports defaulted the same way).
fn allowed_origin(origin: &str, host: Option<&str>, cors: Option<&str>) -> bool {
    let Some(o) = Origin::parse(origin) else {
        return false;
    };
    if let Some(h) = host.and_then(|h| split_host(h, o.default_port()))
        && h.0.eq_ignore_ascii_case(o.host)
        && h.1 == Some(o.port)
    {
        return true;
    }
    cors.and_then(Origin::parse).is_some_and(|c| {
        c.scheme.eq_ignore_ascii_case(o.scheme)
            && c.host.eq_ignore_ascii_case(o.host)
            && c.port == o.port
    })
}

struct Origin<'a> {
    scheme: &'a str,
    host: &'a str,
    port: u16,
}

impl<'a> Origin<'a> {
    /// `scheme://host[:port]` (a trailing `/` tolerated); `null` and anything else: `None`.
    fn parse(s: &'a str) -> Option<Self> {
        let (scheme, rest) = s.split_once("://")?;
        let rest = rest.strip_suffix('/').unwrap_or(rest);
        if !(scheme.eq_ignore_ascii_case("http") || scheme.eq_ignore_ascii_case("https"))
            || rest.is_empty()
            || rest.contains(['/', '?', '#', '@'])
        {
            return None;
        }
        let default = if scheme.eq_ignore_ascii_case("https") {
            443
        } else {
            80
        };
        let (host, port) = split_host(rest, default)?;
        Some(Origin {
            scheme,
            host,
            port: port?,
        })
    }

    fn default_port(&self) -> u16 {
        if self.scheme.eq_ignore_ascii_case("https") {
            443
        } else {
            80
        }
    }
}

/// `host[:port]` or `[v6]:port` into the host and the port (`default` when absent; `None` when
/// the port is not a number).
fn split_host(s: &str, default: u16) -> Option<(&str, Option<u16>)> {
    let (host, port) = if let Some(rest) = s.strip_prefix('[') {
        let (h, after) = rest.split_once(']')?;
        (h, after.strip_prefix(':'))
    } else {
        match s.rsplit_once(':') {
            Some((h, p)) => (h, Some(p)),
            None => (s, None),
        }
    };
    if host.is_empty() {
        return None;
    }
    let port = match port {
        None => Some(default),
        Some(p) => p.parse().ok(),
    };
    Some((host, port))
}

/// DNS rebinding: a page on `evil.example` whose name the attacker re-points at 127.0.0.1 can
/// send same-origin requests to a server on loopback, with `Host: evil.example`. A server with
/// no account and no token therefore answers only a Host that is a loopback name
/// (`localhost`, `*.localhost`), an IP address (a rebinding page always sends its own name) or
/// one of `--public-host`; a request without a Host (not a browser's) passes.
pub fn check_host(headers: &HeaderMap, public_hosts: &[String]) -> Result<(), ApiError> {
    let Some(raw) = headers.get(header::HOST) else {
        return Ok(());
    };
    let host = raw.to_str().unwrap_or("");
    let name = host_name(host);
    let ok = name.eq_ignore_ascii_case("localhost")
        || name.to_ascii_lowercase().ends_with(".localhost")
        || name.parse::<std::net::IpAddr>().is_ok()
        || public_hosts
            .iter()
            .any(|h| host_name(h.trim()).eq_ignore_ascii_case(name));
    if ok {
        return Ok(());
    }
    Err(ApiError::CrossOrigin(format!(
        "this server has no accounts and answers only requests addressed to it by a loopback \
         name, an IP address or a --public-host name, not '{}' (a page that re-points its own \
         name at this server is refused); add the name with --public-host, or turn accounts on",
        crate::db::audit::printable(host, 100)
    )))
}

/// The name of a Host header's value: without the port, and an IPv6 literal without brackets.
fn host_name(host: &str) -> &str {
    if let Some(rest) = host.strip_prefix('[') {
        return rest.split(']').next().unwrap_or(rest);
    }
    match host.rsplit_once(':') {
        Some((name, port)) if port.bytes().all(|b| b.is_ascii_digit()) => name,
        _ => host,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_open_server_answers_loopback_names_ip_addresses_and_its_public_hosts_only() {
        let with_host = |h: &str| {
            let mut m = HeaderMap::new();
            m.insert(header::HOST, HeaderValue::from_str(h).unwrap());
            m
        };
        let public = vec!["kincal.plant.example".to_string()];
        // Host headers, one per word.
        let answered = "localhost LOCALHOST:8080 gui.localhost:3000 127.0.0.1:8080 10.1.2.3 \
                        [::1]:8080 kincal.plant.example:443 Kincal.Plant.Example";
        for ok in answered.split_whitespace() {
            assert!(check_host(&with_host(ok), &public).is_ok(), "{ok}");
        }
        let refused = "rebind.evil.example rebind.evil.example:8080 localhost.evil.example \
                       127.0.0.1.nip.io kincal.plant.example.evil.example";
        for bad in refused.split_whitespace() {
            let e = check_host(&with_host(bad), &public).unwrap_err();
            assert!(e.to_string().contains("--public-host"), "{bad}: {e}");
        }
        assert!(check_host(&HeaderMap::new(), &[]).is_ok());
    }

    #[test]
    fn dotfiles_and_database_files_are_private_also_when_percent_encoded() {
        // Paths, one per word.
        let private = "/.env /.git/config /sub/.hidden/x.js /%2Egit/HEAD /kincal.db \
                       /KINCAL.DB-WAL /a/kincal.db-shm /data.sqlite3 /x%2edb /..%2f.env";
        for p in private.split_whitespace() {
            assert!(is_private(p), "{p} should be private");
        }
        for p in "/ /index.html /app.js /style.css /db.js /a.dbx".split_whitespace() {
            assert!(!is_private(p), "{p} should be served");
        }
    }

    #[test]
    fn attachment_names_are_ascii_with_the_utf8_name_beside() {
        let v = |n: &str| {
            attachment(n, "dataset-7", "csv")
                .to_str()
                .unwrap()
                .to_string()
        };
        assert_eq!(
            v("HP20D run 3"),
            "attachment; filename=\"HP20D_run_3.csv\"; filename*=UTF-8''HP20D%20run%203.csv"
        );
        assert_eq!(
            v("Messung größe.csv"),
            "attachment; filename=\"Messung_gr__e.csv\"; filename*=UTF-8''Messung%20gr%C3%B6%C3%9Fe.csv"
        );
        assert_eq!(
            v("../\"evil\"\r\n.csv"),
            "attachment; filename=\"__evil_.csv\"; filename*=UTF-8''_%22evil%22.csv"
        );
        assert_eq!(
            v("  "),
            "attachment; filename=\"dataset-7.csv\"; filename*=UTF-8''dataset-7.csv"
        );
    }

    #[test]
    fn origins_match_the_host_with_default_ports_and_the_cors_origin() {
        let h = Some("127.0.0.1:8080");
        assert!(allowed_origin("http://127.0.0.1:8080", h, None));
        assert!(!allowed_origin("http://127.0.0.1:8081", h, None));
        assert!(!allowed_origin("http://evil.example", h, None));
        assert!(!allowed_origin("null", h, None));
        assert!(allowed_origin(
            "http://Example.com",
            Some("example.com"),
            None
        ));
        assert!(allowed_origin(
            "https://example.com",
            Some("example.com:443"),
            None
        ));
        assert!(!allowed_origin(
            "https://example.com",
            Some("example.com:80"),
            None
        ));
        assert!(allowed_origin(
            "http://[::1]:3000",
            Some("[::1]:3000"),
            None
        ));
        let cors = Some("http://localhost:5173/");
        assert!(allowed_origin("http://localhost:5173", h, cors));
        assert!(!allowed_origin("http://localhost:5174", h, cors));
        assert!(!allowed_origin("https://localhost:5173", h, cors));
    }
}
