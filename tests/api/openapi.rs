//! The published contract: /api/openapi.json documents every route the routers serve, with
//! the statuses the access table and the layers give, required fields and links.

use crate::helpers::{spawn_app, spawn_app_with};
use kincal::accounts::Role;
use kincal::http::middleware::access::{Need, rule};
use reqwest::Method;
use serde_json::Value;
use std::collections::BTreeSet;

/// (METHOD, path) of every `.route(...)` in src/http/, read from the source.
fn served_routes() -> BTreeSet<(String, String)> {
    let mut dirs = vec![std::path::PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/src/http"
    ))];
    let mut files = Vec::new();
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                dirs.push(path);
            } else if path.extension().is_some_and(|e| e == "rs") {
                files.push(path);
            }
        }
    }
    let mut out = BTreeSet::new();
    for file in files {
        let text = std::fs::read_to_string(file).unwrap();
        for piece in text.split(".route(").skip(1) {
            let Some(start) = piece.find('"') else {
                continue;
            };
            let rest = &piece[start + 1..];
            let end = rest.find('"').unwrap();
            let path = &rest[..end];
            // The call's arguments: up to the parenthesis that closes `.route(`.
            let mut depth = 1;
            let args: String = rest[end + 1..]
                .chars()
                .take_while(|c| {
                    match c {
                        '(' => depth += 1,
                        ')' => depth -= 1,
                        _ => {}
                    }
                    depth > 0
                })
                .collect();
            if path == "/api/{*rest}" {
                continue; // the JSON 404 of every unknown /api path
            }
            if path.starts_with("/help") {
                continue; // the user guide's HTML pages, not the API
            }
            let methods: Vec<&str> = ["get", "post", "delete", "put", "patch"]
                .into_iter()
                .filter(|m| {
                    args.contains(&format!(" {m}("))
                        || args.contains(&format!(".{m}("))
                        || args.contains(&format!("\n{m}("))
                        || args
                            .trim_start_matches([',', ' ', '\n'])
                            .starts_with(&format!("{m}("))
                })
                .collect();
            assert!(!methods.is_empty(), "no method found for {path}: {args}");
            for m in methods {
                out.insert((m.to_uppercase(), path.to_owned()));
            }
        }
    }
    out
}

fn operations(doc: &Value) -> Vec<(String, String, &Value)> {
    let mut out = Vec::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for (m, op) in item.as_object().unwrap() {
            out.push((m.to_uppercase(), path.clone(), op));
        }
    }
    out
}

fn resolve<'a>(doc: &'a Value, schema: &'a Value) -> &'a Value {
    match schema["$ref"].as_str() {
        Some(r) => {
            let name = r.trim_start_matches("#/components/schemas/");
            &doc["components"]["schemas"][name]
        }
        None => schema,
    }
}

#[tokio::test]
async fn the_document_describes_every_route_with_its_statuses_bodies_and_links() {
    let app = spawn_app().await;
    let doc = app.get_json("/api/openapi.json").await;
    let documented: BTreeSet<(String, String)> = operations(&doc)
        .into_iter()
        .map(|(m, p, _)| (m, p))
        .collect();
    let served = served_routes();
    assert!(served.len() > 25, "{served:?}");
    let missing: Vec<_> = served.difference(&documented).collect();
    assert!(missing.is_empty(), "served but not documented: {missing:?}");
    let extra: Vec<_> = documented.difference(&served).collect();
    assert!(extra.is_empty(), "documented but not served: {extra:?}");

    for (m, path, op) in operations(&doc) {
        let what = format!("{m} {path}");
        let method: Method = m.parse().unwrap();
        let responses = op["responses"].as_object().unwrap();
        let r = rule(&method, &path);
        if let Need::Role(role) = r.need {
            assert!(responses.contains_key("401"), "{what} lacks 401");
            if role > Role::Viewer || method != Method::GET {
                assert!(responses.contains_key("403"), "{what} lacks 403");
            }
        } else {
            assert!(
                !responses.contains_key("401"),
                "{what} is open but lists 401"
            );
        }
        for (status, resp) in responses {
            if status.starts_with('4') || status.starts_with('5') {
                assert_eq!(
                    resp["content"]["application/json"]["schema"]["$ref"],
                    "#/components/schemas/ErrorBody",
                    "{what} {status}"
                );
            }
            assert!(
                resp["description"].as_str().is_some_and(|d| !d.is_empty()),
                "{what} {status}"
            );
        }
        let body = &op["requestBody"]["content"]["application/json"]["schema"];
        if body.is_object() {
            let schema = resolve(&doc, body);
            let required = schema["required"].as_array();
            assert!(
                required.is_some_and(|r| !r.is_empty()),
                "{what}: the body schema requires nothing: {schema}"
            );
            for field in required.unwrap() {
                assert!(
                    schema["properties"][field.as_str().unwrap()].is_object(),
                    "{what}: required {field} is no property"
                );
            }
            for s in ["400", "413", "415", "422"] {
                assert!(responses.contains_key(s), "{what} takes JSON but lacks {s}");
            }
        }
        let has_path_param = op["parameters"]
            .as_array()
            .is_some_and(|ps| ps.iter().any(|p| p["in"] == "path"));
        assert_eq!(
            has_path_param,
            path.contains('{'),
            "{what}: path parameters"
        );
        if has_path_param {
            assert!(responses.contains_key("404"), "{what} lacks 404");
        }
    }

    // Links from each create operation to operations that exist and take what it made.
    let ids: BTreeSet<&str> = operations(&doc)
        .iter()
        .map(|(_, _, op)| op["operationId"].as_str().unwrap())
        .collect();
    for (path, status, wanted) in [
        (
            "/api/datasets",
            "201",
            &["get_dataset", "delete_dataset", "create_job"][..],
        ),
        (
            "/api/jobs",
            "202",
            &["get_job", "cancel_job", "export_job", "job_report"][..],
        ),
        (
            "/api/robots",
            "201",
            &["get_robot", "delete_robot", "build_models"][..],
        ),
        (
            "/api/users",
            "201",
            &["get_user", "rotate_user", "revoke_user"][..],
        ),
    ] {
        let links = doc["paths"][path]["post"]["responses"][status]["links"]
            .as_object()
            .unwrap_or_else(|| panic!("POST {path} has no links"));
        for w in wanted {
            assert!(links.contains_key(*w), "POST {path} has no link to {w}");
        }
        for (name, l) in links {
            let target = l["operationId"].as_str().unwrap();
            assert!(
                ids.contains(target),
                "POST {path} links {name} to no operation {target}"
            );
        }
    }
    // The enums of a job request.
    let job = &doc["components"]["schemas"]["JobRequest"];
    for f in [
        "stage",
        "model",
        "solver",
        "bounds",
        "objective",
        "starts_from",
    ] {
        assert!(job["properties"][f].is_object(), "JobRequest.{f}");
    }
    assert_eq!(job["properties"]["starts"]["maximum"], 1000);
}

#[tokio::test]
async fn the_readable_view_is_served_and_linked_from_the_gui() {
    let app = spawn_app_with(|a| {
        a.static_dir = concat!(env!("CARGO_MANIFEST_DIR"), "/static").into();
    })
    .await;
    let page = app.get("/api.html").await;
    assert_eq!(page.status(), 200);
    let html = page.text().await.unwrap();
    assert!(html.contains("api-doc.js"), "{html}");
    assert!(
        !html.contains("<script>") && !html.contains("style="),
        "no inline script or style"
    );
    let js = app.get("/api-doc.js").await;
    assert_eq!(js.status(), 200);
    assert!(js.text().await.unwrap().contains("/api/openapi.json"));
    let index = app.get("/").await.text().await.unwrap();
    assert!(
        index.contains("href=\"api.html\""),
        "the GUI links the API page"
    );
}

/// What schemathesis 4 found: the document's rules are the server's. A value the schema
/// allows is taken, one it refuses is refused, and a reference to nothing is a 404.
#[tokio::test]
async fn the_server_takes_what_the_schema_allows_and_refuses_what_it_does_not() {
    use crate::helpers::{csv_3d, error_of};
    use serde_json::json;
    let app = spawn_app().await;
    let doc = app.get_json("/api/openapi.json").await;
    let s = &doc["components"]["schemas"];
    // Keyword and shape rules are in the schema.
    assert_eq!(s["NewUser"]["properties"]["name"]["minLength"], 1);
    assert_eq!(s["RobotRef"]["oneOf"][0]["minLength"], 1);
    assert_eq!(s["PlanRequest"]["properties"]["encoder"]["minItems"], 3);
    assert_eq!(
        s["RobotSpec"]["properties"]["limits"]["items"]["maxItems"],
        2
    );
    assert_eq!(s["UploadForm"]["additionalProperties"], false);
    let targets = &s["CorrectRequest"]["properties"]["targets"]["items"]["oneOf"];
    assert_eq!(targets.as_array().map(Vec::len), Some(3));
    let upload = &doc["paths"]["/api/datasets"]["post"]["parameters"];
    let unit = upload
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "length_unit")
        .unwrap();
    assert_eq!(unit["schema"]["enum"], json!(["mm", "m", "in"]));
    // Empty cursors, times and keywords are not absent ones: each is refused, naming itself.
    for path in [
        "/api/jobs?cursor=",
        "/api/datasets?cursor=",
        "/api/robots?cursor=",
        "/api/audit?cursor=",
        "/api/audit?since=",
        "/api/audit?outcome=",
    ] {
        let resp = app.get(path).await;
        assert_eq!(resp.status(), 400, "{path}");
        let field = path.split('?').nth(1).unwrap().trim_end_matches('=');
        assert!(error_of(resp).await.starts_with(field), "{path}");
    }
    assert_eq!(app.get("/api/robots?cursor=ff").await.status(), 200);
    // RFC 3339 times in any offset, as the schema's date-time format allows.
    assert_eq!(
        app.get("/api/audit?since=2026-12-13T09:00:00%2B01:00")
            .await
            .status(),
        200
    );
    // JSON Schema's integers include 4.0.
    let id = app.dataset(&csv_3d(30)).await;
    let body = json!({ "dataset_id": id, "robot": "HP20D", "model": "dh-", "stage": "assess", "starts": 4.0, "seed": 7.0 });
    let resp = app.post_json("/api/jobs", &body).await;
    assert_eq!(resp.status(), 202, "{}", error_of(resp).await);
    let half = json!({ "dataset_id": id, "robot": "HP20D", "model": "dh-", "stage": "assess", "starts": 4.5 });
    let resp = app.post_json("/api/jobs", &half).await;
    assert_eq!(resp.status(), 422);
    assert!(
        error_of(resp)
            .await
            .contains("starts: 4.5 is not a whole number")
    );
    // A robot or dataset that does not exist is a 404, as documented.
    let nobody = json!({ "dataset_id": id, "robot": "R2D2" });
    assert_eq!(app.post_json("/api/jobs", &nobody).await.status(), 404);
    let models = app
        .post_json("/api/models", &json!({ "robot": "R2D2" }))
        .await;
    assert_eq!(models.status(), 404);
    for (path, op) in [
        ("/api/jobs", "post"),
        ("/api/models", "post"),
        ("/api/plans", "post"),
    ] {
        assert!(
            doc["paths"][path][op]["responses"]["404"].is_object(),
            "{path}"
        );
    }
    // A form field the schema does not name is refused.
    let form = reqwest::multipart::Form::new()
        .text("file", csv_3d(30))
        .text("colour", "red");
    let resp = app.upload_form(form).await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("unknown form field 'colour'"));
}
