//! Accounts, roles, owners and the audit log.

use crate::helpers::{TestApp, csv_3d, error_of, job, spawn_app, spawn_app_with};
use kincal::calib::robots::find_preset;
use reqwest::Method;
use serde_json::{Value, json};

const BOOT: &str = "boot-s3cret";

/// A server with the bootstrap token and three accounts made through the API.
struct Accounts {
    app: TestApp,
    viewer: String,
    op: String,
    op2: String,
    admin: String,
}

pub(crate) async fn add_user(app: &TestApp, token: &str, name: &str, role: &str) -> String {
    let resp = app
        .client
        .post(app.url("/api/users"))
        .bearer_auth(token)
        .json(&json!({ "name": name, "role": role }))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 201, "add {name}");
    assert_eq!(resp.headers()["cache-control"], "no-store");
    let v: Value = resp.json().await.unwrap();
    assert_eq!(v["role"], role);
    v["token"].as_str().unwrap().to_owned()
}

async fn accounts() -> Accounts {
    accounts_with(|_| {}).await
}

async fn accounts_with(tweak: impl FnOnce(&mut kincal::config::ServeArgs)) -> Accounts {
    let app = spawn_app_with(|a| {
        a.token = Some(BOOT.into());
        tweak(a);
    })
    .await;
    let viewer = add_user(&app, BOOT, "vera", "viewer").await;
    let op = add_user(&app, BOOT, "olga", "operator").await;
    let op2 = add_user(&app, BOOT, "otto", "operator").await;
    let admin = add_user(&app, BOOT, "ada", "admin").await;
    Accounts {
        app,
        viewer,
        op,
        op2,
        admin,
    }
}

async fn call(
    app: &TestApp,
    token: Option<&str>,
    method: Method,
    path: &str,
    body: &Body,
) -> reqwest::Response {
    let mut rb = app.client.request(method, app.url(path));
    if let Some(t) = token {
        rb = rb.bearer_auth(t);
    }
    rb = match body {
        Body::None => rb,
        Body::Json(v) => rb.json(v),
        Body::Csv(c) => rb.header("content-type", "text/csv").body(c.clone()),
    };
    rb.send().await.expect("request")
}

#[derive(Clone)]
enum Body {
    None,
    Json(Value),
    Csv(String),
}

/// What a row's path names, made fresh for each caller by `olga` (an operator), so that one
/// caller's delete does not change what the next one sees.
#[derive(Clone, Copy)]
enum Fresh {
    Nothing,
    /// A dataset no job uses.
    Dataset,
    /// A finished job (its cancel answers 409 to whoever may cancel it).
    FinishedJob,
    /// A robot saved by the admin.
    Robot,
    /// A viewer account.
    User,
}

/// A Stage 2 job by `token`'s caller, run to success.
async fn finished_job(app: &TestApp, ds: &str, token: &str) -> String {
    let body = job(ds, json!({ "stage": "identify" }));
    let r = call(
        app,
        Some(token),
        Method::POST,
        "/api/jobs",
        &Body::Json(body),
    )
    .await;
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let done = app.wait_finished_as(&id, token).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    id
}

/// A list page as `token`'s caller sees it, with its next-cursor.
async fn page(app: &TestApp, token: &str, path: &str) -> (Vec<Value>, Option<String>) {
    let r = call(app, Some(token), Method::GET, path, &Body::None).await;
    assert_eq!(r.status(), 200, "{path}");
    let next = r
        .headers()
        .get("next-cursor")
        .map(|v| v.to_str().unwrap().to_owned());
    (
        r.json::<Value>().await.unwrap().as_array().unwrap().clone(),
        next,
    )
}

#[tokio::test]
async fn every_route_answers_each_caller_as_the_access_table_says() {
    // The table sends more failed authentications than a minute's allowance; the limit has
    // tests of its own (audit_bounds.rs).
    let acc = accounts_with(|a| a.auth_failures_per_minute = 0).await;
    let app = &acc.app;
    let ds = upload_as(app, &acc.op).await;
    let jid = {
        let body = job(&ds, json!({}));
        let r = call(
            app,
            Some(&acc.op),
            Method::POST,
            "/api/jobs",
            &Body::Json(body),
        )
        .await;
        assert_eq!(r.status(), 202);
        let id = r.json::<Value>().await.unwrap()["id"]
            .as_str()
            .unwrap()
            .to_owned();
        assert_eq!(
            app.wait_finished_as(&id, &acc.op).await["status"],
            "succeeded"
        );
        id
    };
    let robot = |name: &str| {
        let mut spec = serde_json::to_value(find_preset("HP20D").unwrap().to_spec()).unwrap();
        spec["name"] = json!(name);
        spec
    };
    let correct = json!({ "targets": [ { "q": [10, 20, -10, 5, 30, 0] } ] });
    let csv = Body::Csv(csv_3d(30));
    // Callers: none, a made-up token, viewer, the owner (olga), another operator, the admin,
    // the bootstrap token.
    let callers: [Option<&str>; 7] = [
        None,
        Some("kct_0000"),
        Some(&acc.viewer),
        Some(&acc.op),
        Some(&acc.op2),
        Some(&acc.admin),
        Some(BOOT),
    ];
    let g = Method::GET;
    let p = Method::POST;
    let d = Method::DELETE;
    const READ: [u16; 7] = [401, 401, 200, 200, 200, 200, 200];
    const ADMIN_READ: [u16; 7] = [401, 401, 403, 403, 403, 200, 200];
    const OPEN: [u16; 7] = [200; 7];
    let rows: Vec<(Method, String, Body, Fresh, [u16; 7])> = vec![
        (
            g.clone(),
            "/healthz".into(),
            Body::None,
            Fresh::Nothing,
            OPEN,
        ),
        (
            g.clone(),
            "/api/openapi.json".into(),
            Body::None,
            Fresh::Nothing,
            OPEN,
        ),
        (
            g.clone(),
            "/api/me".into(),
            Body::None,
            Fresh::Nothing,
            READ,
        ),
        (
            g.clone(),
            "/api/robots".into(),
            Body::None,
            Fresh::Nothing,
            READ,
        ),
        (
            g.clone(),
            "/api/robots/HP20D".into(),
            Body::None,
            Fresh::Nothing,
            READ,
        ),
        (
            g.clone(),
            "/api/datasets".into(),
            Body::None,
            Fresh::Nothing,
            READ,
        ),
        (
            g.clone(),
            format!("/api/datasets/{ds}"),
            Body::None,
            Fresh::Nothing,
            READ,
        ),
        (
            g.clone(),
            format!("/api/datasets/{ds}/csv"),
            Body::None,
            Fresh::Nothing,
            READ,
        ),
        (
            g.clone(),
            "/api/jobs".into(),
            Body::None,
            Fresh::Nothing,
            READ,
        ),
        (
            g.clone(),
            format!("/api/jobs/{jid}"),
            Body::None,
            Fresh::Nothing,
            READ,
        ),
        (
            g.clone(),
            format!("/api/jobs/{jid}/export?format=urdf"),
            Body::None,
            Fresh::Nothing,
            READ,
        ),
        (
            g.clone(),
            format!("/api/jobs/{jid}/report"),
            Body::None,
            Fresh::Nothing,
            READ,
        ),
        (
            g.clone(),
            "/api/nope".into(),
            Body::None,
            Fresh::Nothing,
            [401, 401, 404, 404, 404, 404, 404],
        ),
        (
            g.clone(),
            "/api/users".into(),
            Body::None,
            Fresh::Nothing,
            ADMIN_READ,
        ),
        (
            g.clone(),
            "/api/users/olga".into(),
            Body::None,
            Fresh::Nothing,
            ADMIN_READ,
        ),
        (
            g.clone(),
            "/api/audit".into(),
            Body::None,
            Fresh::Nothing,
            ADMIN_READ,
        ),
        // Computations that store nothing are reads.
        (
            p.clone(),
            format!("/api/jobs/{jid}/correct"),
            Body::Json(correct),
            Fresh::Nothing,
            READ,
        ),
        (
            p.clone(),
            format!("/api/jobs/{jid}/predict"),
            Body::Json(json!({ "joints": [[10, 20, -10, 5, 30, 0]] })),
            Fresh::Nothing,
            READ,
        ),
        (
            p.clone(),
            format!("/api/jobs/{jid}/validate"),
            Body::Json(json!({ "dataset_id": ds })),
            Fresh::Nothing,
            READ,
        ),
        (
            p.clone(),
            "/api/models".into(),
            Body::Json(json!({ "robot": "HP20D", "targets": 2 })),
            Fresh::Nothing,
            READ,
        ),
        // Writes.
        (
            p.clone(),
            "/api/datasets".into(),
            csv,
            Fresh::Nothing,
            [401, 401, 403, 201, 201, 201, 201],
        ),
        (
            d.clone(),
            "/api/datasets/{}".into(),
            Body::None,
            Fresh::Dataset,
            [401, 401, 403, 204, 403, 204, 204],
        ),
        (
            p.clone(),
            "/api/jobs/{}/cancel".into(),
            Body::None,
            Fresh::FinishedJob,
            [401, 401, 403, 409, 403, 409, 409],
        ),
        (
            d.clone(),
            "/api/jobs/{}".into(),
            Body::None,
            Fresh::FinishedJob,
            [401, 401, 403, 204, 403, 204, 204],
        ),
        (
            p.clone(),
            "/api/robots".into(),
            Body::Json(Value::Null),
            Fresh::Nothing,
            [401, 401, 403, 403, 403, 201, 201],
        ),
        (
            d.clone(),
            "/api/robots/{}".into(),
            Body::None,
            Fresh::Robot,
            [401, 401, 403, 403, 403, 204, 204],
        ),
        (
            p.clone(),
            "/api/users".into(),
            Body::Json(Value::Null),
            Fresh::Nothing,
            [401, 401, 403, 403, 403, 201, 201],
        ),
        (
            p.clone(),
            "/api/users/{}/rotate".into(),
            Body::None,
            Fresh::User,
            [401, 401, 403, 403, 403, 200, 200],
        ),
        (
            d.clone(),
            "/api/users/{}".into(),
            Body::None,
            Fresh::User,
            [401, 401, 403, 403, 403, 204, 204],
        ),
        (
            Method::PUT,
            "/api/jobs".into(),
            Body::None,
            Fresh::Nothing,
            [401, 401, 405, 405, 405, 405, 405],
        ),
    ];
    let mut serial = 0;
    for (method, path, body, fresh, want) in rows {
        for (caller, (token, want)) in callers.iter().zip(want).enumerate() {
            serial += 1;
            let path = match fresh {
                Fresh::Nothing => path.clone(),
                Fresh::Dataset => {
                    let r = call(
                        app,
                        Some(&acc.op),
                        Method::POST,
                        "/api/datasets",
                        &Body::Csv(csv_3d(30)),
                    )
                    .await;
                    let id = r.json::<Value>().await.unwrap()["id"]
                        .as_str()
                        .unwrap()
                        .to_owned();
                    path.replace("{}", &id.to_string())
                }
                Fresh::FinishedJob => path.replace("{}", &finished_job(app, &ds, &acc.op).await),
                Fresh::Robot => {
                    let name = format!("arm{serial}");
                    let r = call(
                        app,
                        Some(&acc.admin),
                        Method::POST,
                        "/api/robots",
                        &Body::Json(robot(&name)),
                    )
                    .await;
                    assert_eq!(r.status(), 201);
                    path.replace("{}", &name)
                }
                Fresh::User => {
                    let name = format!("u{serial}");
                    add_user(app, BOOT, &name, "viewer").await;
                    path.replace("{}", &name)
                }
            };
            let body = match (&body, path.as_str()) {
                (Body::Json(Value::Null), "/api/robots") => {
                    Body::Json(robot(&format!("new{serial}")))
                }
                (Body::Json(Value::Null), "/api/users") => {
                    Body::Json(json!({ "name": format!("n{serial}"), "role": "viewer" }))
                }
                (b, _) => b.clone(),
            };
            let resp = call(app, *token, method.clone(), &path, &body).await;
            let got = resp.status().as_u16();
            let text = resp.text().await.unwrap_or_default();
            assert_eq!(got, want, "{method} {path} by caller {caller}: {text}");
            if got == 401 {
                assert!(text.contains("token") || text.contains("Bearer"), "{text}");
            }
            if got == 403 {
                assert!(
                    text.contains("role") || text.contains("belongs to"),
                    "{text}"
                );
            }
        }
    }
}

#[tokio::test]
async fn without_accounts_everything_is_open_and_the_first_admin_turns_them_on() {
    let app = spawn_app().await;
    let me = app.get_json("/api/me").await;
    assert_eq!(
        me,
        json!({ "accounts": false, "name": null, "role": "admin" })
    );
    let ds = app.dataset(&csv_3d(10)).await;
    let view = app.get_json(&format!("/api/datasets/{ds}")).await;
    assert_eq!(
        view["owner"],
        Value::Null,
        "nothing is owned with accounts off"
    );
    // Anyone may add the first account (the server is open); from then on it takes a token.
    let token = add_user(&app, "ignored", "root", "admin").await;
    assert_eq!(app.get("/api/datasets").await.status(), 401);
    let resp = app
        .client
        .get(app.url("/api/me"))
        .bearer_auth(&token)
        .send()
        .await
        .unwrap();
    let me: Value = resp.json().await.unwrap();
    assert_eq!(
        me,
        json!({ "accounts": true, "name": "root", "role": "admin" })
    );
    // An operator may not delete what was uploaded while accounts were off; an admin may.
    let op = add_user(&app, &token, "olga", "operator").await;
    let path = format!("/api/datasets/{ds}");
    let resp = call(&app, Some(&op), Method::DELETE, &path, &Body::None).await;
    assert_eq!(resp.status(), 403);
    assert!(error_of(resp).await.contains("nobody"));
    let resp = call(&app, Some(&token), Method::DELETE, &path, &Body::None).await;
    assert_eq!(resp.status(), 204);
}

#[tokio::test]
async fn rotated_and_revoked_tokens_stop_working_at_once() {
    let acc = accounts().await;
    let app = &acc.app;
    let ok = |t: String| async move {
        call(app, Some(&t), Method::GET, "/api/jobs", &Body::None)
            .await
            .status()
            .as_u16()
    };
    assert_eq!(ok(acc.viewer.clone()).await, 200);
    let resp = call(
        app,
        Some(&acc.admin),
        Method::POST,
        "/api/users/vera/rotate",
        &Body::None,
    )
    .await;
    assert_eq!(resp.status(), 200);
    let new: Value = resp.json().await.unwrap();
    let new = new["token"].as_str().unwrap().to_owned();
    assert_ne!(new, acc.viewer);
    assert_eq!(ok(acc.viewer.clone()).await, 401, "the old token is dead");
    assert_eq!(ok(new.clone()).await, 200);
    let resp = call(
        app,
        Some(&acc.admin),
        Method::DELETE,
        "/api/users/vera",
        &Body::None,
    )
    .await;
    assert_eq!(resp.status(), 204);
    assert_eq!(ok(new.clone()).await, 401, "a revoked token is dead");
    // The revoked account is gone as a resource; the list keeps it for the record (below).
    let gone = call(
        app,
        Some(&acc.admin),
        Method::GET,
        "/api/users/vera",
        &Body::None,
    )
    .await;
    assert_eq!(gone.status(), 404);
    let users = call(
        app,
        Some(&acc.admin),
        Method::GET,
        "/api/users",
        &Body::None,
    )
    .await;
    let users: Value = users.json().await.unwrap();
    let vera = users
        .as_array()
        .unwrap()
        .iter()
        .find(|u| u["name"] == "vera")
        .unwrap();
    assert!(vera["revoked_at"].is_string(), "{vera}");
    assert!(
        vera.get("token").is_none() && vera.get("token_hash").is_none(),
        "{vera}"
    );
    // The admin may not lock every admin out: ada is the only account admin, but the
    // bootstrap token is not an account, so revoking ada is refused.
    let resp = call(
        app,
        Some(BOOT),
        Method::DELETE,
        "/api/users/ada",
        &Body::None,
    )
    .await;
    assert_eq!(resp.status(), 409);
    assert!(error_of(resp).await.contains("last active admin"));
    // Bad requests name what is wrong.
    let resp = call(
        app,
        Some(BOOT),
        Method::POST,
        "/api/users",
        &Body::Json(json!({ "name": "x y", "role": "viewer" })),
    )
    .await;
    assert_eq!(resp.status(), 422);
    let resp = call(
        app,
        Some(BOOT),
        Method::POST,
        "/api/users",
        &Body::Json(json!({ "name": "xy", "role": "root" })),
    )
    .await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("role"));
    let resp = call(
        app,
        Some(BOOT),
        Method::POST,
        "/api/users",
        &Body::Json(json!({ "name": "OLGA", "role": "viewer" })),
    )
    .await;
    assert_eq!(resp.status(), 409, "names are unique regardless of case");
    // The database holds hashes, not tokens.
    let hashes = kincal::db::testing::token_hashes(&app.pool).await.unwrap();
    for h in &hashes {
        assert_eq!(h.len(), 32);
        assert!(!String::from_utf8_lossy(h).contains("kct_"));
    }
}

#[tokio::test]
async fn lists_show_and_filter_the_owner() {
    let acc = accounts().await;
    let app = &acc.app;
    for t in [&acc.op, &acc.op, &acc.op2] {
        let r = call(
            app,
            Some(t),
            Method::POST,
            "/api/datasets",
            &Body::Csv(csv_3d(30)),
        )
        .await;
        assert_eq!(r.status(), 201);
        assert!(r.json::<Value>().await.unwrap()["owner"].is_string());
    }
    assert_eq!(page(app, &acc.viewer, "/api/datasets").await.0.len(), 3);
    let olga = page(app, &acc.viewer, "/api/datasets?owner=olga").await.0;
    assert_eq!(olga.len(), 2);
    assert!(olga.iter().all(|d| d["owner"] == "olga"));
    assert_eq!(
        page(app, &acc.viewer, "/api/datasets?owner=OTTO")
            .await
            .0
            .len(),
        1,
        "owner filters ignore case"
    );
    let otto = page(app, &acc.viewer, "/api/datasets?owner=otto").await.0;
    let ds = otto[0]["id"].as_str().unwrap().to_owned();
    let r = call(
        app,
        Some(&acc.op2),
        Method::POST,
        "/api/jobs",
        &Body::Json(job(&ds, json!({}))),
    )
    .await;
    assert_eq!(r.status(), 202);
    let jobs = call(
        app,
        Some(&acc.viewer),
        Method::GET,
        "/api/jobs?owner=otto",
        &Body::None,
    )
    .await;
    let jobs: Value = jobs.json().await.unwrap();
    assert_eq!(jobs.as_array().unwrap().len(), 1);
    assert_eq!(jobs[0]["owner"], "otto");
    let none = call(
        app,
        Some(&acc.viewer),
        Method::GET,
        "/api/jobs?owner=olga",
        &Body::None,
    )
    .await;
    assert_eq!(
        none.json::<Value>()
            .await
            .unwrap()
            .as_array()
            .unwrap()
            .len(),
        0
    );
}

#[tokio::test]
async fn the_audit_log_records_allowed_and_refused_writes_and_cannot_be_changed() {
    let acc = accounts().await;
    let app = &acc.app;
    let r = call(
        app,
        Some(&acc.op),
        Method::POST,
        "/api/datasets",
        &Body::Csv(csv_3d(10)),
    )
    .await;
    assert_eq!(r.status(), 201);
    let ds = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let r = call(
        app,
        Some(&acc.viewer),
        Method::POST,
        "/api/datasets",
        &Body::Csv(csv_3d(10)),
    )
    .await;
    assert_eq!(r.status(), 403);
    let r = call(
        app,
        None,
        Method::DELETE,
        &format!("/api/datasets/{ds}"),
        &Body::None,
    )
    .await;
    assert_eq!(r.status(), 401);
    let r = call(
        app,
        Some(&acc.op2),
        Method::DELETE,
        &format!("/api/datasets/{ds}"),
        &Body::None,
    )
    .await;
    assert_eq!(r.status(), 403);
    let r = call(
        app,
        Some(&acc.op),
        Method::POST,
        "/api/datasets",
        &Body::Csv("q1,x\n1,2\n".into()),
    )
    .await;
    assert_eq!(r.status(), 422);
    // Reads are not logged.
    call(
        app,
        Some(&acc.viewer),
        Method::GET,
        "/api/datasets",
        &Body::None,
    )
    .await;

    let (all, _) = page(app, &acc.admin, "/api/audit?action=dataset").await;
    assert_eq!(all.len(), 5, "{all:#?}");
    // Newest first.
    let (bad, created) = (&all[0], &all[4]);
    assert_eq!(created["actor"], "olga");
    assert_eq!(created["role"], "operator");
    assert_eq!(created["action"], "dataset.create");
    assert_eq!(created["resource"], format!("dataset {ds}"));
    assert_eq!(created["status"], 201);
    assert_eq!(created["outcome"], "ok");
    assert!(
        created["remote"]
            .as_str()
            .unwrap()
            .starts_with("127.0.0.1:"),
        "{created}"
    );
    assert!(created["at"].as_str().unwrap().ends_with('Z'));
    assert_eq!(bad["outcome"], "rejected");
    assert!(bad["detail"].is_string());
    let (refused, _) = page(app, &acc.admin, "/api/audit?outcome=refused&action=dataset").await;
    assert_eq!(refused.len(), 3);
    let anon = refused.iter().find(|e| e["status"] == 401).unwrap();
    assert_eq!(anon["actor"], Value::Null);
    assert_eq!(anon["action"], "dataset.delete");
    assert_eq!(anon["resource"], format!("dataset {ds}"));
    let otto = refused.iter().find(|e| e["actor"] == "otto").unwrap();
    assert!(
        otto["detail"]
            .as_str()
            .unwrap()
            .contains("belongs to 'olga'"),
        "{otto}"
    );
    let vera = refused.iter().find(|e| e["actor"] == "vera").unwrap();
    assert!(
        vera["detail"].as_str().unwrap().contains("operator role"),
        "{vera}"
    );
    // The account changes are logged too, as the bootstrap token's.
    let (made, _) = page(
        app,
        &acc.admin,
        "/api/audit?action=user.create&actor=(token)",
    )
    .await;
    assert_eq!(made.len(), 4);
    // Pages.
    let (first, next) = page(app, &acc.admin, "/api/audit?limit=2").await;
    assert_eq!(first.len(), 2);
    let next = next.expect("a next page");
    let r = call(
        app,
        Some(&acc.admin),
        Method::GET,
        &format!("/api/audit?limit=2&cursor={next}"),
        &Body::None,
    )
    .await;
    let page2: Value = r.json().await.unwrap();
    assert!(page2[0]["id"].as_i64() < first[1]["id"].as_i64());
    let r = call(
        app,
        Some(&acc.admin),
        Method::GET,
        "/api/audit?since=yesterday",
        &Body::None,
    )
    .await;
    assert_eq!(r.status(), 400);
    let (later, _) = page(app, &acc.admin, "/api/audit?since=2999-01-01").await;
    assert!(later.is_empty());
    // No route changes it, and neither can SQL.
    for m in [Method::DELETE, Method::PUT, Method::POST] {
        let r = call(app, Some(&acc.admin), m.clone(), "/api/audit", &Body::None).await;
        assert_eq!(r.status(), 405, "{m} /api/audit");
    }
    use kincal::db::testing::{erase_audit, rewrite_audit};
    for (sql, refused) in [
        ("UPDATE", rewrite_audit(&app.pool).await),
        ("DELETE", erase_audit(&app.pool).await),
    ] {
        assert!(
            refused.unwrap_err().to_string().contains("append-only"),
            "{sql}"
        );
    }
}

/// `token`'s upload of a small 3D dataset: its id.
async fn upload_as(app: &TestApp, token: &str) -> String {
    let r = call(
        app,
        Some(token),
        Method::POST,
        "/api/datasets",
        &Body::Csv(csv_3d(30)),
    )
    .await;
    assert_eq!(r.status(), 201);
    r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned()
}

#[tokio::test]
async fn an_operator_queues_jobs_only_on_its_own_datasets_and_only_its_share_of_the_queue() {
    // No workers: every accepted job stays queued.
    let acc = accounts_with(|a| {
        a.workers = Some(0);
        a.max_queued = 10;
        a.max_queued_per_user = Some(2);
    })
    .await;
    let app = &acc.app;
    let olgas = upload_as(app, &acc.op).await;
    let ottos = upload_as(app, &acc.op2).await;
    // Another operator's dataset, as the job's data or its validation data: 403, nothing queued.
    let r = submit(app, &acc.op2, job(&olgas, json!({}))).await;
    assert_eq!(r.status(), 403);
    let e = error_of(r).await;
    assert!(
        e.contains("belongs to 'olga'") && e.contains("own datasets"),
        "{e}"
    );
    let r = submit(
        app,
        &acc.op2,
        job(&ottos, json!({ "validation_dataset_id": olgas })),
    )
    .await;
    assert_eq!(r.status(), 403);
    assert!(error_of(r).await.contains("validation_dataset_id"));
    assert_eq!(app.job_count().await, 0);
    // The owner and an admin may.
    assert_eq!(
        submit(app, &acc.op, job(&olgas, json!({}))).await.status(),
        202
    );
    assert_eq!(
        submit(app, &acc.admin, job(&olgas, json!({})))
            .await
            .status(),
        202
    );
    // olga's share is two waiting jobs; otto's share is his own.
    assert_eq!(
        submit(app, &acc.op, job(&olgas, json!({}))).await.status(),
        202
    );
    let r = submit(app, &acc.op, job(&olgas, json!({}))).await;
    assert_eq!(r.status(), 429);
    let e = error_of(r).await;
    assert!(
        e.contains("2 jobs waiting") && e.contains("--max-queued-per-user"),
        "{e}"
    );
    assert_eq!(
        submit(app, &acc.op2, job(&ottos, json!({}))).await.status(),
        202
    );
    assert_eq!(app.job_count().await, 4);
}

async fn submit(app: &TestApp, token: &str, body: Value) -> reqwest::Response {
    call(
        app,
        Some(token),
        Method::POST,
        "/api/jobs",
        &Body::Json(body),
    )
    .await
}

#[tokio::test]
async fn viewers_busy_with_corrections_leave_a_compute_slot_for_an_operators_uploads() {
    let acc = accounts_with(|a| a.max_sync_compute = Some(2)).await;
    let app = &acc.app;
    let ds = upload_as(app, &acc.op).await;
    let jid = finished_job(app, &ds, &acc.op).await;
    let viewers = [
        acc.viewer.clone(),
        add_user(app, BOOT, "vicky", "viewer").await,
        add_user(app, BOOT, "viktor", "viewer").await,
    ];
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let busy = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut load = Vec::new();
    for token in viewers {
        let (app_url, client) = (
            app.url(&format!("/api/jobs/{jid}/correct")),
            app.client.clone(),
        );
        let (stop, busy) = (stop.clone(), busy.clone());
        load.push(tokio::spawn(async move {
            let body = crate::limits::unreachable_targets(1000);
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let r = client
                    .post(&app_url)
                    .bearer_auth(&token)
                    .json(&body)
                    .send()
                    .await;
                if r.is_ok_and(|r| r.status() == 503) {
                    busy.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                }
            }
        }));
    }
    // While three viewers keep the pool busy, every upload of an operator finds its slot.
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    for _ in 0..10 {
        let r = call(
            app,
            Some(&acc.op),
            Method::POST,
            "/api/datasets",
            &Body::Csv(csv_3d(30)),
        )
        .await;
        assert_eq!(r.status(), 201, "{}", r.text().await.unwrap());
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for l in load {
        l.await.unwrap();
    }
    // The viewers were really contending: beyond their share, they were told to retry.
    assert!(busy.load(std::sync::atomic::Ordering::Relaxed) > 0);
}
