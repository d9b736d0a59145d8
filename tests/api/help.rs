//! The help pages: every page of `docs/` served as HTML under `/help`, without a token, under
//! the CSP, with links between the pages and their anchors that resolve.

use crate::helpers::{spawn_app, spawn_app_with};
use std::collections::HashMap;

const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; \
                   object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

/// The URL of every `docs/**/*.md` file on disk: `/help` for `docs/README.md`, else
/// `/help/<path without .md>`.
fn page_urls() -> Vec<String> {
    fn walk(root: &std::path::Path, dir: &std::path::Path, out: &mut Vec<String>) {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                walk(root, &path, out);
            } else if path.extension().is_some_and(|e| e == "md") {
                let rel: Vec<_> = path
                    .strip_prefix(root)
                    .unwrap()
                    .iter()
                    .map(|p| p.to_string_lossy().into_owned())
                    .collect();
                let key = rel.join("/");
                let key = key.strip_suffix(".md").unwrap();
                out.push(match key {
                    "README" => "/help".to_owned(),
                    k => format!("/help/{k}"),
                });
            }
        }
    }
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs");
    let mut out = Vec::new();
    walk(&root, &root, &mut out);
    out.sort();
    assert!(out.len() >= 2, "docs/ has pages: {out:?}");
    out
}

/// The values of every `name="..."` attribute in `html` (a simple scan; the pages are
/// pulldown-cmark's output and our own template).
fn attrs(html: &str, name: &str) -> Vec<String> {
    let needle = format!(" {name}=\"");
    let mut out = Vec::new();
    let mut rest = html;
    while let Some(i) = rest.find(&needle) {
        rest = &rest[i + needle.len()..];
        let end = rest.find('"').expect("a closing quote");
        out.push(rest[..end].replace("&amp;", "&"));
        rest = &rest[end..];
    }
    out
}

#[tokio::test]
async fn every_page_of_docs_is_served_as_html_with_the_csp() {
    let app = spawn_app().await;
    for url in page_urls() {
        let resp = app.client.get(app.url(&url)).send().await.unwrap();
        assert_eq!(resp.status(), 200, "GET {url}");
        let h = resp.headers();
        let get = |n: &str| {
            h.get(n)
                .and_then(|v| v.to_str().ok())
                .unwrap_or("")
                .to_owned()
        };
        assert!(
            get("content-type").starts_with("text/html"),
            "{url}: {}",
            get("content-type")
        );
        assert_eq!(get("content-security-policy"), CSP, "CSP of {url}");
        assert_eq!(get("x-content-type-options"), "nosniff", "{url}");
        let html = resp.text().await.unwrap();
        assert!(html.starts_with("<!DOCTYPE html>"), "{url}");
        assert!(html.contains("<meta charset=\"utf-8\">"), "{url}");
        assert!(html.contains("<title>") && html.contains("<h1"), "{url}");
        assert!(html.contains("href=\"/help/help.css\""), "{url}");
        assert!(html.contains("<a href=\"/\""), "{url} links the GUI");
        assert!(
            html.contains("<a href=\"/help\""),
            "{url} links the contents"
        );
        for bad in ["<script", "<style", " style=", " src=\"", "href=\"http"] {
            assert!(!html.contains(bad), "{url} has {bad}");
        }
        if url != "/help" {
            let md = app.client.get(app.url(&format!("{url}.md"))).send().await;
            let md = md.unwrap();
            assert_eq!(md.status(), 200, "GET {url}.md");
            assert_eq!(md.text().await.unwrap(), html, "{url}.md is the same page");
        }
    }
    let css = app.get("/help/help.css").await;
    assert_eq!(css.status(), 200);
    let ctype = css.headers()["content-type"].to_str().unwrap().to_owned();
    assert!(ctype.starts_with("text/css"), "{ctype}");
    assert_eq!(css.headers()["content-security-policy"], CSP);
}

#[tokio::test]
async fn every_help_link_and_anchor_resolves() {
    let app = spawn_app().await;
    // The ids of every page fetched so far, by path (None: not a page).
    let mut ids: HashMap<String, Option<Vec<String>>> = HashMap::new();
    let mut links = Vec::new();
    for url in page_urls() {
        let html = app.get(&url).await.text().await.unwrap();
        ids.insert(url.clone(), Some(attrs(&html, "id")));
        for href in attrs(&html, "href") {
            links.push((url.clone(), href));
        }
    }
    let mut checked = 0;
    for (from, href) in &links {
        let (path, anchor) = match href.split_once('#') {
            Some((p, a)) => (p, Some(a)),
            None => (href.as_str(), None),
        };
        let path = if path.is_empty() { from.as_str() } else { path };
        if !path.starts_with("/help") {
            continue;
        }
        if !ids.contains_key(path) {
            let resp = app.get(path).await;
            assert_eq!(
                resp.status(),
                200,
                "{from} links {href}, which is not served"
            );
            let html = resp
                .headers()
                .get("content-type")
                .is_some_and(|t| t.to_str().unwrap().starts_with("text/html"));
            let body = resp.text().await.unwrap();
            ids.insert(path.to_owned(), html.then(|| attrs(&body, "id")));
        }
        if let Some(a) = anchor {
            let target = ids[path].as_ref().expect("an anchor into a page");
            assert!(
                target.iter().any(|id| id == a),
                "{from} links {href}: {path} has no id \"{a}\""
            );
        }
        checked += 1;
    }
    // The contents page, the stylesheet, each page's navigation and the cross-references.
    assert!(checked > 100, "only {checked} help links checked");
    let anchored = links
        .iter()
        .filter(|(_, h)| h.starts_with("/help") && h.contains('#'))
        .count();
    assert!(
        anchored >= 3,
        "the pages link each other's headings ({anchored})"
    );
}

#[tokio::test]
async fn an_unknown_help_page_is_a_404() {
    let app = spawn_app().await;
    for url in [
        "/help/nothing",
        "/help/guide/nothing.md",
        "/help/../Cargo.toml",
    ] {
        let resp = app.get(url).await;
        assert_eq!(resp.status(), 404, "GET {url}");
        assert_eq!(resp.headers()["content-security-policy"], CSP, "{url}");
    }
}

#[tokio::test]
async fn the_help_needs_no_token_and_the_gui_links_it() {
    let app = spawn_app_with(|a| {
        a.token = Some("help-test-token".into());
        a.static_dir = concat!(env!("CARGO_MANIFEST_DIR"), "/static").into();
    })
    .await;
    // No `Authorization` header: the API refuses, the help and the GUI answer.
    let open = |path: &str| app.client.get(app.url(path)).send();
    assert_eq!(open("/api/robots").await.unwrap().status(), 401);
    for path in ["/help", "/help/guide/models", "/help/help.css", "/"] {
        assert_eq!(open(path).await.unwrap().status(), 200, "GET {path}");
    }
    let index = open("/").await.unwrap().text().await.unwrap();
    assert!(
        index.contains("<a href=\"/help\" class=\"api-link\">Help</a>"),
        "the GUI's top bar links the help"
    );
}
