//! Browser protections: the CSP and friends on every answer, the dataset CSV as an attachment,
//! no dotfiles or database files from the static directory, cross-site writes refused.

use crate::helpers::{TestApp, csv_3d, error_of, job, spawn_app, spawn_app_with};
use reqwest::Response;
use serde_json::json;

const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; \
                   object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

fn assert_protected(resp: &Response, what: &str) {
    let h = resp.headers();
    let get = |name: &str| h.get(name).and_then(|v| v.to_str().ok()).unwrap_or("");
    assert_eq!(get("content-security-policy"), CSP, "CSP of {what}");
    assert!(!get("content-security-policy").contains("unsafe-inline"));
    assert_eq!(
        get("x-content-type-options"),
        "nosniff",
        "nosniff on {what}"
    );
    assert_eq!(
        get("referrer-policy"),
        "no-referrer",
        "referrer policy of {what}"
    );
}

/// A server whose static directory holds an index page, a script, dotfiles and database files.
async fn app_with_private_files() -> (TestApp, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    std::fs::write(p.join("index.html"), "<h1>kincal</h1>").unwrap();
    std::fs::write(p.join("app.js"), "export {};").unwrap();
    std::fs::write(p.join(".env"), "SECRET=1").unwrap();
    std::fs::create_dir_all(p.join(".git")).unwrap();
    std::fs::write(p.join(".git/config"), "[core]").unwrap();
    std::fs::create_dir_all(p.join("sub/.hidden")).unwrap();
    std::fs::write(p.join("sub/.hidden/x.js"), "1").unwrap();
    std::fs::write(p.join("sub/ok.js"), "2").unwrap();
    for f in [
        "kincal.db",
        "kincal.db-wal",
        "kincal.db-shm",
        "old.sqlite",
        "old.sqlite3",
        "UPPER.DB",
    ] {
        std::fs::write(p.join(f), "SQLite format 3").unwrap();
    }
    let static_dir = p.to_owned();
    let app = spawn_app_with(|a| a.static_dir = static_dir).await;
    (app, dir)
}

#[tokio::test]
async fn every_kind_of_answer_carries_the_csp_nosniff_and_no_referrer() {
    let (app, _dir) = app_with_private_files().await;
    let json = app.get("/api/robots").await;
    assert_eq!(json.status(), 200);
    assert_protected(&json, "a JSON answer");
    let not_found = app.get("/api/nothing").await;
    assert_eq!(not_found.status(), 404);
    assert_protected(&not_found, "an API 404");
    let invalid = app
        .post_json("/api/jobs", &json!({"dataset_id": "x"}))
        .await;
    assert_eq!(invalid.status(), 422);
    assert_protected(&invalid, "a 422 error");
    let page = app.get("/").await;
    assert_eq!(page.status(), 200);
    assert_protected(&page, "the index page");
    let script = app.get("/app.js").await;
    assert_eq!(script.status(), 200);
    assert_protected(&script, "a static script");
    let missing = app.get("/missing.js").await;
    assert_eq!(missing.status(), 404);
    assert_protected(&missing, "a static 404");
    let hidden = app.get("/.env").await;
    assert_eq!(hidden.status(), 404);
    assert_protected(&hidden, "a hidden file's 404");
    let css = app.get("/api/report.css").await;
    assert_eq!(css.status(), 200);
    assert_protected(&css, "the report stylesheet");
}

#[tokio::test]
async fn the_static_directory_never_serves_dotfiles_or_database_files() {
    let (app, _dir) = app_with_private_files().await;
    for path in [
        "/.env",
        "/.git/config",
        "/%2Eenv",
        "/%2egit/config",
        "/sub/.hidden/x.js",
        "/kincal.db",
        "/kincal.db-wal",
        "/kincal.db-shm",
        "/kincal%2Edb",
        "/old.sqlite",
        "/old.sqlite3",
        "/UPPER.DB",
    ] {
        let resp = app.get(path).await;
        assert_eq!(resp.status(), 404, "GET {path}");
        let body = resp.text().await.unwrap();
        assert!(
            !body.contains("SECRET") && !body.contains("SQLite"),
            "{path}: {body}"
        );
    }
    assert_eq!(app.get("/sub/ok.js").await.text().await.unwrap(), "2");
    assert_eq!(app.get("/").await.text().await.unwrap(), "<h1>kincal</h1>");
}

#[tokio::test]
async fn the_servers_own_database_is_not_served_when_the_static_dir_holds_it() {
    if crate::helpers::on_postgres() {
        return; // no database file to serve
    }
    let app = spawn_app_with(|a| {
        let kincal::db::Location::File(db) = &a.db else {
            unreachable!("SQLite")
        };
        a.static_dir = db.parent().unwrap().to_owned();
    })
    .await;
    app.dataset(&csv_3d(30)).await;
    for path in ["/kincal.db", "/kincal.db-wal", "/kincal.db-shm"] {
        assert_eq!(app.get(path).await.status(), 404, "GET {path}");
    }
}

#[tokio::test]
async fn the_report_links_a_stylesheet_and_has_no_inline_style() {
    let app = spawn_app().await;
    let ds = app.dataset(&csv_3d(30)).await;
    let id = app.submit(job(&ds, json!({}))).await;
    let url = app.url(&format!("/api/jobs/{id}/report"));
    let resp = app.get(&format!("/api/jobs/{id}/report")).await;
    assert_eq!(resp.status(), 200);
    assert_protected(&resp, "the HTML report");
    let html = resp.text().await.unwrap();
    assert!(
        !html.contains("<style") && !html.contains("style="),
        "{html}"
    );
    assert!(!html.contains("<script"), "{html}");
    let href = html
        .split("<link rel=\"stylesheet\" href=\"")
        .nth(1)
        .and_then(|s| s.split('"').next())
        .expect("the report links a stylesheet");
    let css_url = reqwest::Url::parse(&url).unwrap().join(href).unwrap();
    assert_eq!(css_url.path(), "/api/report.css");
    let css = app.client.get(css_url).send().await.unwrap();
    assert_eq!(css.status(), 200);
    let ctype = css.headers()["content-type"].to_str().unwrap().to_owned();
    assert!(ctype.starts_with("text/css"), "{ctype}");
    assert!(
        css.text()
            .await
            .unwrap()
            .contains("tr.flagged{background:#fde2e0}")
    );
}

#[tokio::test]
async fn a_dataset_csv_downloads_as_an_attachment_named_after_the_dataset() {
    let app = spawn_app().await;
    let csv = csv_3d(30);
    let resp = app
        .post_raw(
            "/api/datasets?name=HP20D%20run%2F3%20%C3%BC%22.csv",
            "text/csv",
            csv.clone().into_bytes(),
        )
        .await;
    assert_eq!(resp.status(), 201);
    let id = crate::helpers::id_of(&resp.json::<serde_json::Value>().await.unwrap());
    let resp = app.get(&format!("/api/datasets/{id}/csv")).await;
    assert_eq!(resp.status(), 200);
    assert_protected(&resp, "the dataset CSV");
    let cd = resp.headers()["content-disposition"]
        .to_str()
        .unwrap()
        .to_owned();
    assert_eq!(
        cd,
        "attachment; filename=\"HP20D_run_3___.csv\"; filename*=UTF-8''HP20D%20run_3%20%C3%BC%22.csv"
    );
    assert_eq!(resp.text().await.unwrap(), csv);
}

async fn post_dataset(app: &TestApp, headers: &[(&str, &str)]) -> Response {
    let mut rb = app
        .client
        .post(app.url("/api/datasets?name=origin"))
        .header("content-type", "text/csv")
        .body(csv_3d(30));
    for (k, v) in headers {
        rb = rb.header(*k, *v);
    }
    rb.send().await.unwrap()
}

#[tokio::test]
async fn a_write_from_another_sites_page_is_refused_with_403_and_nothing_stored() {
    let app = spawn_app().await;
    for headers in [
        vec![("origin", "http://evil.example")],
        vec![("origin", "null")],
        vec![("origin", "http://127.0.0.1:1")],
        vec![("sec-fetch-site", "cross-site")],
        vec![
            ("origin", "http://evil.example"),
            ("sec-fetch-site", "same-origin"),
        ],
    ] {
        let resp = post_dataset(&app, &headers).await;
        assert_eq!(resp.status(), 403, "{headers:?}");
        assert_protected(&resp, "a refused write");
        let msg = error_of(resp).await;
        assert!(msg.contains("another site"), "{headers:?}: {msg}");
    }
    assert_eq!(app.dataset_count().await, 0);

    let ds = app.dataset(&csv_3d(30)).await;
    let resp = app
        .client
        .post(app.url("/api/jobs"))
        .header("origin", "https://evil.example")
        .json(&job(&ds, json!({})))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 403);
    assert!(
        error_of(resp)
            .await
            .contains("Origin 'https://evil.example'")
    );
    assert_eq!(app.job_count().await, 0);
    let resp = app
        .client
        .delete(app.url(&format!("/api/datasets/{ds}")))
        .header("origin", "http://evil.example")
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 403);
    assert_eq!(app.dataset_count().await, 1);
    // Each refusal is in the audit log, with the reason.
    let refused = app.get_json("/api/audit?outcome=refused").await;
    let refused = refused.as_array().unwrap();
    assert_eq!(refused.len(), 7, "{refused:#?}");
    assert!(refused.iter().all(|e| e["status"] == 403));
    assert!(
        refused[0]["detail"]
            .as_str()
            .unwrap()
            .contains("another site")
    );
    assert_eq!(refused[0]["action"], "dataset.delete");
}

#[tokio::test]
async fn a_cross_site_write_is_refused_even_with_the_right_token() {
    let app = spawn_app_with(|a| a.token = Some("s3cret-token-0123456789".into())).await;
    let resp = post_dataset(
        &app,
        &[
            ("origin", "http://evil.example"),
            ("authorization", "Bearer s3cret-token-0123456789"),
        ],
    )
    .await;
    assert_eq!(resp.status(), 403);
    assert_eq!(app.dataset_count().await, 0);
}

#[tokio::test]
async fn same_origin_and_origin_less_writes_are_accepted() {
    let app = spawn_app().await;
    let own = app.address.clone();
    for headers in [
        vec![("origin", own.as_str())],
        vec![("origin", own.as_str()), ("sec-fetch-site", "same-origin")],
        vec![],
        vec![("sec-fetch-site", "same-origin")],
        vec![("sec-fetch-site", "none")],
    ] {
        let resp = post_dataset(&app, &headers).await;
        assert_eq!(resp.status(), 201, "{headers:?}");
    }
    assert_eq!(app.dataset_count().await, 5);
    // Reads are never refused, whatever their origin.
    let resp = app
        .client
        .get(app.url("/api/datasets"))
        .header("origin", "http://evil.example")
        .header("sec-fetch-site", "cross-site")
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 200);
}

#[tokio::test]
async fn a_write_from_the_cors_origin_is_accepted() {
    let app = spawn_app_with(|a| a.cors_origin = Some("http://gui.example:5173".into())).await;
    let resp = post_dataset(
        &app,
        &[
            ("origin", "http://gui.example:5173"),
            ("sec-fetch-site", "cross-site"),
        ],
    )
    .await;
    assert_eq!(resp.status(), 201);
    assert_eq!(
        resp.headers()["access-control-allow-origin"],
        "http://gui.example:5173"
    );
    let resp = post_dataset(&app, &[("origin", "http://gui.example:5174")]).await;
    assert_eq!(resp.status(), 403);
    assert_eq!(app.dataset_count().await, 1);
}

#[tokio::test]
async fn a_cors_preflight_and_the_connection_caps_503_carry_the_headers_too() {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let app = spawn_app_with(|a| {
        a.cors_origin = Some("http://gui.example".into());
        a.max_connections = 1;
    })
    .await;
    let preflight = app
        .client
        .request(reqwest::Method::OPTIONS, app.url("/api/datasets"))
        .header("origin", "http://gui.example")
        .header("access-control-request-method", "POST")
        .send()
        .await
        .unwrap();
    assert!(preflight.status().is_success(), "{}", preflight.status());
    assert_protected(&preflight, "a CORS preflight");
    drop(preflight);

    let addr = app.address.trim_start_matches("http://").to_owned();
    let _held = tokio::net::TcpStream::connect(&addr).await.unwrap();
    let mut answer = String::new();
    for _ in 0..100 {
        let mut tcp = tokio::net::TcpStream::connect(&addr).await.unwrap();
        let _ = tcp
            .write_all(b"GET /healthz HTTP/1.1\r\nHost: kincal\r\nConnection: close\r\n\r\n")
            .await;
        let mut buf = Vec::new();
        let _ = tokio::time::timeout(
            std::time::Duration::from_secs(10),
            tcp.read_to_end(&mut buf),
        )
        .await;
        answer = String::from_utf8_lossy(&buf).to_ascii_lowercase();
        if answer.starts_with("http/1.1 503") {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
    assert!(answer.starts_with("http/1.1 503"), "{answer}");
    assert!(
        answer.contains(&format!(
            "content-security-policy: {}\r\n",
            CSP.to_ascii_lowercase()
        )),
        "{answer}"
    );
    assert!(
        answer.contains("x-content-type-options: nosniff\r\n"),
        "{answer}"
    );
    assert!(
        answer.contains("referrer-policy: no-referrer\r\n"),
        "{answer}"
    );
}
