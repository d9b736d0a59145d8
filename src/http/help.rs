//! The documentation of `docs/`, compiled into the binary and served as HTML under `/help`
//! (the GUI's "Help" link): readable offline, without a token, under the server's CSP.
//!
//! `GET /help` is `docs/README.md`, `GET /help/guide/models` (or `.../models.md`) is
//! `docs/guide/models.md`. Links between the pages are rewritten to those URLs, headings get
//! GitHub's `id` slugs so that `#anchors` keep working, links to files outside `docs/` become
//! plain text, and raw HTML in the Markdown is shown as text. The pages link one stylesheet,
//! `/help/help.css`; there is no inline style or script.

use super::AppState;
use axum::Router;
use axum::extract::Path;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use pulldown_cmark::{Alignment, CowStr, Event, Options, Parser, Tag, TagEnd};
use std::collections::HashMap;
use std::sync::LazyLock;

/// Every page of `docs/`, by its path there, in the order of the navigation. A unit test
/// checks that every `docs/**/*.md` file is here.
macro_rules! pages {
    ($($path:literal),* $(,)?) => {
        &[$(($path, include_str!(concat!("../../docs/", $path)))),*]
    };
}
const PAGES: &[(&str, &str)] = pages![
    "README.md",
    "guide/data-files.md",
    "guide/models.md",
    "guide/real-measurements.md",
    "guide/nongeometric.md",
    "guide/planning.md",
    "guide/results.md",
    "guide/benchmarks.md",
    "operations/security.md",
    "operations/limits.md",
    "operations/faults.md",
    "operations/scaling.md",
    "operations/maintenance.md",
    "api.md",
];

const CSS: &str = include_str!("help.css");
const HTML: &str = "text/html; charset=utf-8";

pub fn router() -> Router<AppState> {
    Router::new()
        .route("/help", get(index))
        .route("/help/", get(index))
        .route("/help/help.css", get(css))
        .route("/help/{*page}", get(page))
}

async fn index() -> Response {
    serve("")
}

async fn page(Path(page): Path<String>) -> Response {
    serve(&page)
}

async fn css() -> Response {
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("text/css; charset=utf-8"),
        )],
        CSS,
    )
        .into_response()
}

/// Answers the page a `/help/...` path names (empty: the index), or an HTML 404.
fn serve(asked: &str) -> Response {
    let key = asked.trim_matches('/');
    let key = key.strip_suffix(".md").unwrap_or(key);
    let path = if key.is_empty() {
        "README.md".to_owned()
    } else {
        format!("{key}.md")
    };
    let html_type = [(header::CONTENT_TYPE, HeaderValue::from_static(HTML))];
    match RENDERED.get(path.as_str()) {
        Some(html) => (html_type, html.as_str()).into_response(),
        None => (StatusCode::NOT_FOUND, html_type, not_found(asked)).into_response(),
    }
}

/// Every page, rendered once.
static RENDERED: LazyLock<HashMap<&'static str, String>> = LazyLock::new(|| {
    let titles: Vec<(&str, String)> = PAGES.iter().map(|(p, md)| (*p, title_of(md))).collect();
    PAGES
        .iter()
        .map(|(path, md)| {
            let (body, title) = (body_html(path, md), title_of(md));
            (*path, document(&title, &nav(&titles, Some(path)), &body))
        })
        .collect()
});

/// The URL a page of `docs/` is served at.
fn url_of(path: &str) -> String {
    let key = path.strip_suffix(".md").unwrap_or(path);
    match key {
        "README" => "/help".to_owned(),
        _ => format!("/help/{key}"),
    }
}

/// Where a link of page `from` goes when served: another page (its URL and the anchor), the
/// same page's anchor, or an outside URL as it is. `None` for a file outside `docs/` or
/// anything that is not a page: the link becomes plain text.
fn rewrite_link(from: &str, dest: &str) -> Option<String> {
    if dest.starts_with('#') || dest.contains("://") || dest.starts_with("mailto:") {
        return Some(dest.to_owned());
    }
    if dest.starts_with('/') {
        return Some(dest.to_owned()); // a URL of this server
    }
    let (file, anchor) = match dest.split_once('#') {
        Some((f, a)) => (f, format!("#{a}")),
        None => (dest, String::new()),
    };
    let mut parts: Vec<&str> = from.split('/').collect();
    parts.pop(); // the page's own file name
    for seg in file.split('/') {
        match seg {
            "" | "." => {}
            ".." => {
                parts.pop()?;
            }
            s => parts.push(s),
        }
    }
    let mut target = parts.join("/");
    if file.ends_with('/') || target.is_empty() {
        target = if target.is_empty() {
            "README.md".to_owned()
        } else {
            format!("{target}/README.md")
        };
    }
    PAGES
        .iter()
        .any(|(p, _)| *p == target)
        .then(|| url_of(&target) + &anchor)
}

/// GitHub's heading anchor: lower case, punctuation dropped (but `-` and `_`), spaces to `-`.
pub fn slug(text: &str) -> String {
    text.to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

fn options() -> Options {
    Options::ENABLE_TABLES
}

/// The text of a page's first heading (its title).
fn title_of(md: &str) -> String {
    let mut title = String::new();
    let mut inside = false;
    for ev in Parser::new_ext(md, options()) {
        match ev {
            Event::Start(Tag::Heading { .. }) => inside = true,
            Event::End(TagEnd::Heading(_)) => break,
            Event::Text(t) | Event::Code(t) if inside => title.push_str(&t),
            _ => {}
        }
    }
    if title.is_empty() {
        "kincal".to_owned()
    } else {
        title
    }
}

/// A page's Markdown as HTML, with anchors on its headings and its links rewritten.
fn body_html(path: &str, md: &str) -> String {
    let events: Vec<Event> = Parser::new_ext(md, options()).collect();
    let mut out: Vec<Event> = Vec::with_capacity(events.len());
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut dropped_link = false;
    for (i, ev) in events.iter().enumerate() {
        let ev = match ev.clone() {
            Event::Start(Tag::Heading {
                level,
                classes,
                attrs,
                ..
            }) => {
                let text: String = events[i + 1..]
                    .iter()
                    .take_while(|e| !matches!(e, Event::End(TagEnd::Heading(_))))
                    .filter_map(|e| match e {
                        Event::Text(t) | Event::Code(t) => Some(t.as_ref()),
                        _ => None,
                    })
                    .collect();
                let base = slug(&text);
                let n = seen.entry(base.clone()).or_insert(0);
                let id = if *n == 0 { base } else { format!("{base}-{n}") };
                *n += 1;
                Event::Start(Tag::Heading {
                    level,
                    id: Some(CowStr::from(id)),
                    classes,
                    attrs,
                })
            }
            Event::Start(Tag::Link {
                link_type,
                dest_url,
                title,
                id,
            }) => match rewrite_link(path, &dest_url) {
                Some(dest) => Event::Start(Tag::Link {
                    link_type,
                    dest_url: CowStr::from(dest),
                    title,
                    id,
                }),
                None => {
                    dropped_link = true;
                    continue;
                }
            },
            Event::End(TagEnd::Link) if dropped_link => {
                dropped_link = false;
                continue;
            }
            // Alignment would come out as `style=` attributes, which the CSP refuses.
            Event::Start(Tag::Table(cols)) => {
                Event::Start(Tag::Table(vec![Alignment::None; cols.len()]))
            }
            // Raw HTML is not expected in the pages; shown as text, never passed through.
            Event::Html(h) | Event::InlineHtml(h) => Event::Text(h),
            ev => ev,
        };
        out.push(ev);
    }
    let mut html = String::new();
    pulldown_cmark::html::push_html(&mut html, out.into_iter());
    html
}

/// The list of every page, the current one marked.
fn nav(titles: &[(&str, String)], current: Option<&str>) -> String {
    let mut s = String::from("<nav class=\"pages\" aria-label=\"Help pages\">\n<ul>\n");
    for (path, title) in titles {
        let mark = if Some(*path) == current {
            " aria-current=\"page\""
        } else {
            ""
        };
        s.push_str(&format!(
            "<li><a href=\"{}\"{mark}>{}</a></li>\n",
            url_of(path),
            esc(title)
        ));
    }
    s.push_str("</ul>\n</nav>\n");
    s
}

/// A whole HTML page around a rendered body.
fn document(title: &str, nav: &str, body: &str) -> String {
    format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{title} · kincal help</title>\n<link rel=\"icon\" href=\"data:,\">\n\
         <link rel=\"stylesheet\" href=\"/help/help.css\">\n</head>\n<body>\n\
         <header class=\"topbar\">\n<a href=\"/\" class=\"home\">kincal</a>\n\
         <a href=\"/help\" class=\"contents\">Help</a>\n</header>\n\
         <div class=\"layout\">\n{nav}<main>\n{body}</main>\n</div>\n</body>\n</html>\n",
        title = esc(title),
    )
}

fn not_found(asked: &str) -> String {
    let titles: Vec<(&str, String)> = PAGES.iter().map(|(p, md)| (*p, title_of(md))).collect();
    let body = format!(
        "<h1>No such help page</h1>\n<p>There is no page <code>/help/{}</code>. \
         The pages are listed beside this text and on <a href=\"/help\">the contents page</a>.</p>\n",
        esc(asked)
    );
    document("No such help page", &nav(&titles, None), &body)
}

fn esc(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The `.md` files under `dir`, as paths relative to `root` with `/` separators.
    fn markdown_files(root: &std::path::Path, dir: &std::path::Path, out: &mut Vec<String>) {
        for entry in std::fs::read_dir(dir).expect("read docs/") {
            let path = entry.expect("a directory entry").path();
            if path.is_dir() {
                markdown_files(root, &path, out);
            } else if path.extension().is_some_and(|e| e == "md") {
                let rel = path.strip_prefix(root).unwrap();
                let parts: Vec<_> = rel.iter().map(|p| p.to_string_lossy()).collect();
                out.push(parts.join("/"));
            }
        }
    }

    #[test]
    fn help_compiles_in_every_markdown_file_of_docs() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("docs");
        let mut files = Vec::new();
        markdown_files(&root, &root, &mut files);
        files.sort();
        for f in &files {
            assert!(
                PAGES.iter().any(|(p, _)| p == f),
                "docs/{f} is not in help.rs's PAGES table: add it there"
            );
        }
        let mut listed: Vec<String> = PAGES.iter().map(|(p, _)| p.to_string()).collect();
        listed.sort();
        assert_eq!(listed, files, "PAGES names each file of docs/ once");
    }

    #[test]
    fn help_slugs_are_githubs() {
        assert_eq!(slug("Scaling out (PostgreSQL)"), "scaling-out-postgresql");
        assert_eq!(
            slug("Several reflectors: the IRB120's three together"),
            "several-reflectors-the-irb120s-three-together"
        );
        assert_eq!(slug("A typed client"), "a-typed-client");
        assert_eq!(slug("--model auto_x"), "--model-auto_x");
    }

    #[test]
    fn help_links_are_rewritten_to_served_urls() {
        let r = |from, to| rewrite_link(from, to);
        assert_eq!(
            r("README.md", "guide/models.md#bounds").as_deref(),
            Some("/help/guide/models#bounds")
        );
        assert_eq!(
            r("guide/models.md", "../api.md#the-api-contract").as_deref(),
            Some("/help/api#the-api-contract")
        );
        assert_eq!(
            r("guide/models.md", "results.md").as_deref(),
            Some("/help/guide/results")
        );
        assert_eq!(r("api.md", "README.md").as_deref(), Some("/help"));
        assert_eq!(r("api.md", "#ids").as_deref(), Some("#ids"));
        assert_eq!(r("api.md", "../examples/client.py"), None);
        assert_eq!(r("guide/results.md", "../../tests/stored_results.rs"), None);
        assert_eq!(r("guide/models.md", "nowhere.md"), None);
    }

    #[test]
    fn help_pages_get_anchors_plain_text_for_outside_links_and_no_raw_html() {
        let html = body_html(
            "guide/x.md",
            "# Title\n\n## Bounds\n\n## Bounds\n\nSee [models](models.md#bounds), \
             [`tests/a.rs`](../../tests/a.rs) and <b onclick=\"x()\">bold</b>.\n\n\
             | a | b |\n|:--|--:|\n| 1 | 2 |\n",
        );
        assert!(html.contains("<h2 id=\"bounds\">"), "{html}");
        assert!(html.contains("<h2 id=\"bounds-1\">"), "{html}");
        assert!(
            html.contains("<a href=\"/help/guide/models#bounds\">models</a>"),
            "{html}"
        );
        assert!(
            html.contains(" <code>tests/a.rs</code> and"),
            "an outside link is plain text: {html}"
        );
        assert!(
            html.contains("&lt;b onclick"),
            "raw HTML is escaped: {html}"
        );
        assert!(!html.contains("style="), "no alignment styles: {html}");
    }
}
