//! The parts of the OpenAPI document that follow from the service's layers rather than from
//! one handler: the error statuses every operation can return (from the access table, the
//! JSON extractor, the body limit, the timeout and the database), each with the `ErrorBody`,
//! and the links from each create operation to the operations that use what it made.

use crate::accounts::Role;
use crate::http::middleware::access::{self, Need};
use axum::http::Method;
use serde_json::{Map, Value, json};

/// Completes utoipa's document in place.
pub fn complete(doc: &mut Value) {
    add_self(doc);
    let Some(paths) = doc.get_mut("paths").and_then(Value::as_object_mut) else {
        return;
    };
    for (path, item) in paths.iter_mut() {
        let Some(item) = item.as_object_mut() else {
            continue;
        };
        for (method, op) in item.iter_mut() {
            let Ok(m) = method.to_ascii_uppercase().parse::<Method>() else {
                continue;
            };
            add_statuses(&m, path, op);
            mark_uuid_ids(path, op);
        }
    }
    add_links(doc);
    super::rules::apply(doc);
    // A real upload (24 simulated HP20D poses), so that a reader, and a tool that follows
    // the links, can start from a dataset that exists.
    let csv = &mut doc["paths"]["/api/datasets"]["post"]["requestBody"]["content"]["text/csv"];
    if csv.is_object() {
        csv["example"] = json!(include_str!("upload_example.csv"));
    }
}

/// `GET /api/openapi.json` itself (served by `openapi::router`, open to anyone).
fn add_self(doc: &mut Value) {
    doc["paths"]["/api/openapi.json"] = json!({ "get": {
        "tags": ["health"],
        "operationId": "openapi_json",
        "summary": "This document (OpenAPI 3.1).",
        "security": [{}],
        "responses": { "200": {
            "description": "the OpenAPI document",
            "content": { "application/json": { "schema": { "type": "object" } } }
        } }
    } });
}

/// Datasets and jobs are named by UUIDs in their paths (`{id}`); robots and users by name.
fn mark_uuid_ids(path: &str, op: &mut Value) {
    if !(path.starts_with("/api/datasets/{id}") || path.starts_with("/api/jobs/{id}")) {
        return;
    }
    let Some(params) = op["parameters"].as_array_mut() else {
        return;
    };
    for p in params {
        if p["in"] == "path" && p["name"] == "id" {
            p["schema"] =
                json!({ "type": "string", "format": "uuid", "pattern": super::rules::UUID });
            p["description"] = json!("the public id (a UUID) the create operation returned");
        }
    }
}

fn has_param(op: &Value, place: &str) -> bool {
    op["parameters"]
        .as_array()
        .is_some_and(|ps| ps.iter().any(|p| p["in"] == place))
}

/// Adds the statuses the layers around `op` give, and the error body to every error status.
fn add_statuses(method: &Method, path: &str, op: &mut Value) {
    let rule = access::rule(method, path);
    let write = !matches!(*method, Method::GET | Method::HEAD);
    let body_types: Vec<String> = op["requestBody"]["content"]
        .as_object()
        .map(|c| c.keys().cloned().collect())
        .unwrap_or_default();
    let json_body = body_types.iter().any(|t| t == "application/json");
    let query = has_param(op, "query");
    let in_path = has_param(op, "path");
    let mut add = |status: u16, why: &str| {
        if let Some(responses) = op["responses"].as_object_mut() {
            responses
                .entry(status.to_string())
                .or_insert_with(|| json!({ "description": why }));
        }
    };
    if let Need::Role(role) = rule.need {
        add(
            401,
            "accounts are on and the request has no token, or a wrong, rotated or revoked one",
        );
        if role > Role::Viewer || write {
            add(
                403,
                "the caller's role is below the route's, it does not own what it changes, or the \
                 write comes from another site's page",
            );
        }
    }
    if json_body {
        add(400, "the body is not well-formed JSON");
        add(
            413,
            "the body is larger than this server's limit for JSON bodies (--json-limit)",
        );
        add(
            415,
            "the body is not sent as 'Content-Type: application/json'",
        );
        add(
            422,
            "a field is missing, of the wrong type or out of range; the message names it",
        );
    } else if !body_types.is_empty() {
        add(400, "a malformed multipart body");
    }
    if query {
        add(
            400,
            "a query parameter is malformed (or a cursor this list did not give)",
        );
    }
    if in_path {
        add(404, "nothing has this id or name");
    }
    if rule.need != Need::Open || path == "/healthz" {
        add(
            408,
            "the request took longer than --request-timeout (--upload-timeout for uploads)",
        );
        add(
            503,
            "the database is busy or read-only, or every synchronous-computation slot is \
             taken: try again after Retry-After",
        );
    }
    if write && rule.need != Need::Open {
        add(
            507,
            "the disk is full or a storage quota (--max-datasets, --max-db-mb) is reached: \
             nothing was stored",
        );
    }
    describe_responses(op);
}

/// A description for every response that has none, and the error body (and the headers of
/// 401 and 503) on every error response.
fn describe_responses(op: &mut Value) {
    let Some(responses) = op["responses"].as_object_mut() else {
        return;
    };
    for (status, resp) in responses.iter_mut() {
        if !status.starts_with('4') && !status.starts_with('5') {
            if resp["description"].as_str().is_none_or(str::is_empty) {
                resp["description"] = json!(match status.as_str() {
                    "201" => "created",
                    "202" => "accepted",
                    "204" => "done; no body",
                    _ => "OK",
                });
            }
            continue;
        }
        if resp["description"].as_str().is_none_or(str::is_empty) {
            resp["description"] = json!("an error; the body says what and where");
        }
        resp["content"] = json!({ "application/json": {
            "schema": { "$ref": "#/components/schemas/ErrorBody" }
        } });
        if status == "401" {
            resp["headers"] = json!({ "www-authenticate": {
                "description": "Bearer", "schema": { "type": "string" }
            } });
        }
        if status == "503" {
            resp["headers"] = json!({ "retry-after": {
                "description": "seconds to wait before trying again",
                "schema": { "type": "string" }
            } });
        }
    }
}

/// A link to `op` with `parameters` (path parameter name -> expression) or a body to merge.
fn link(op: &str, description: &str, params: &[(&str, &str)], body: Option<Value>) -> Value {
    let mut l = Map::new();
    l.insert("operationId".into(), json!(op));
    l.insert("description".into(), json!(description));
    if !params.is_empty() {
        let p: Map<String, Value> = params
            .iter()
            .map(|(k, v)| ((*k).to_owned(), json!(v)))
            .collect();
        l.insert("parameters".into(), Value::Object(p));
    }
    if let Some(b) = body {
        l.insert("requestBody".into(), b);
    }
    Value::Object(l)
}

const ID: &str = "$response.body#/id";
const NAME: &str = "$response.body#/name";

/// Links to each of `ops` (operation, what it does) with the path parameter `name` taken
/// from `expr`.
fn by_id(ops: &[(&str, &str)], name: &str, expr: &str) -> Vec<(String, Value)> {
    ops.iter()
        .map(|(op, what)| ((*op).to_owned(), link(op, what, &[(name, expr)], None)))
        .collect()
}

/// The links of a new job: the operations that take its id.
fn job_links() -> Vec<(String, Value)> {
    by_id(
        &[
            ("get_job", "the new job"),
            ("cancel_job", "cancel the new job"),
            ("delete_job", "delete the new job"),
            ("export_job", "the calibrated robot, once the job succeeded"),
            (
                "correct_targets",
                "joint values for targets, once the job succeeded",
            ),
            (
                "predict_points",
                "the calibrated model's tool poses for joint readings, once the job succeeded",
            ),
            ("validate_job", "the job's models on held-out data"),
            ("job_report", "the job's HTML report"),
            (
                "joint_residuals",
                "each point's remaining error and joint readings, once the job succeeded",
            ),
        ],
        "id",
        ID,
    )
}

/// The links of each create operation: its new resource's id (or name) into the operations
/// that take it. A plan answered at once (200) stores nothing; one queued as a job (202)
/// links to the job.
fn add_links(doc: &mut Value) {
    let mut dataset = by_id(
        &[
            ("get_dataset", "the new dataset"),
            ("get_dataset_csv", "the new dataset as CSV"),
            ("delete_dataset", "delete the new dataset"),
        ],
        "id",
        ID,
    );
    dataset.push((
        "create_job".into(),
        link(
            "create_job",
            "a DH(-) job on the new dataset (the upload example is an HP20D's)",
            &[],
            Some(json!({ "dataset_id": ID, "robot": "HP20D", "model": "dh-" })),
        ),
    ));
    let job = job_links();
    let mut robot = by_id(
        &[
            ("get_robot", "the saved robot"),
            ("delete_robot", "delete the saved robot"),
        ],
        "name",
        NAME,
    );
    for (op, what) in [
        ("build_models", "the saved robot's models"),
        ("create_job", "a job with the saved robot"),
        ("create_plan", "poses planned for the saved robot"),
    ] {
        robot.push((
            op.to_owned(),
            link(op, what, &[], Some(json!({ "robot": NAME }))),
        ));
    }
    let user = by_id(
        &[
            ("get_user", "the new account"),
            ("rotate_user", "a new token for the account"),
            ("revoke_user", "revoke the account"),
        ],
        "name",
        NAME,
    );
    // A plan too large to answer at once is queued: its 202 names a job.
    let plan_job = by_id(
        &[
            ("get_job", "the plan job (its result is the plan)"),
            ("cancel_job", "cancel the plan job"),
            ("delete_job", "delete the plan job"),
        ],
        "id",
        ID,
    );
    for (path, method, status, links) in [
        ("/api/plans", "post", "202", plan_job),
        ("/api/datasets", "post", "201", dataset),
        ("/api/jobs", "post", "202", job),
        ("/api/robots", "post", "201", robot),
        ("/api/users", "post", "201", user),
    ] {
        let resp = &mut doc["paths"][path][method]["responses"][status];
        if resp.is_object() {
            resp["links"] = Value::Object(links.into_iter().collect());
        }
    }
}
