use crate::auth::add_user;
use crate::helpers::{error_of, id_of, spawn_app, spawn_app_with};
use kincal::calib::robots::find_preset;
use serde_json::{Value, json};

#[tokio::test]
async fn a_plan_returns_poses_predictions_and_csv() {
    let app = spawn_app().await;
    let resp = app
        .post_json(
            "/api/plans",
            &json!({"robot": "MH6", "kind": "3d", "points": 24, "model": "dh-",
                    "calibrate_tool": true, "curve": true, "candidates": 1000}),
        )
        .await;
    assert_eq!(resp.status(), 200);
    let body: Value = resp.json().await.unwrap();
    let plan = &body["plan"];
    assert_eq!(plan["points"], 24);
    assert_eq!(plan["poses"].as_array().unwrap().len(), 24);
    assert!(plan["predicted_rms_mm"].as_f64().unwrap() < plan["random_rms_mm"].as_f64().unwrap());
    assert!(plan["curve"].as_array().unwrap().len() >= 5);
    let csv = body["csv"].as_str().unwrap();
    assert!(csv.starts_with("q1,q2,q3,q4,q5,q6\n"));
    assert_eq!(csv.lines().count(), 25);
}

#[tokio::test]
async fn a_saved_robots_limits_bound_its_plan() {
    let app = spawn_app().await;
    let mut spec = serde_json::to_value(find_preset("HP20D").unwrap().to_spec()).unwrap();
    spec["name"] = json!("narrow arm");
    spec["limits"] = json!([
        [-90, 90],
        [-20, 60],
        [-30, 120],
        [-90, 90],
        [-30, 120],
        [-180, 180]
    ]);
    assert_eq!(app.post_json("/api/robots", &spec).await.status(), 201);
    let r = app.get_json("/api/robots/narrow%20arm").await;
    assert_eq!(r["spec"]["limits"][1], json!([-20.0, 60.0]));
    let body: Value = app
        .post_json(
            "/api/plans",
            &json!({"robot": "narrow arm", "kind": "3d", "points": 20, "model": "dh--",
                    "candidates": 500}),
        )
        .await
        .json()
        .await
        .unwrap();
    for q in body["plan"]["poses"].as_array().unwrap() {
        let q2 = q[1].as_f64().unwrap();
        assert!((-20.0..=60.0).contains(&q2), "{q}");
    }
}

#[tokio::test]
async fn bad_limits_and_oversized_plans_get_422_naming_the_cause() {
    let app = spawn_app().await;
    let mut spec = serde_json::to_value(find_preset("HP20D").unwrap().to_spec()).unwrap();
    spec["name"] = json!("bad limits");
    spec["limits"] = json!([[0, 10], [5, -5], [0, 1], [0, 1], [0, 1], [0, 1]]);
    let resp = app.post_json("/api/robots", &spec).await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("limits[1] (joint 2)"));

    // Checked before anything is queued: a plan job is never a bad request.
    let resp = app
        .post_json(
            "/api/plans",
            &json!({"robot": "HP20D", "kind": "3d", "points": 1000, "model": "dh-",
                    "candidates": 60000}),
        )
        .await;
    assert_eq!(resp.status(), 422);
    let e = error_of(resp).await;
    assert!(e.contains("at most 50000"), "{e}");
    assert_eq!(app.job_count().await, 0);

    let resp = app
        .post_json(
            "/api/plans",
            &json!({"robot": "HP20D", "kind": "3d", "points": 30,
                                         "model": "dh-", "limits": {"q7": [0, 1]}}),
        )
        .await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("unknown joint 'q7'"));

    let resp = app
        .post_json(
            "/api/plans",
            &json!({"robot": "HP20D", "kind": "3d", "pionts": 30}),
        )
        .await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("pionts"));
}

#[tokio::test]
async fn the_plan_route_is_in_the_openapi_document() {
    let app = spawn_app().await;
    let doc = app.get_json("/api/openapi.json").await;
    assert!(doc["paths"]["/api/plans"]["post"].is_object());
    assert!(doc["components"]["schemas"]["PlanRequest"].is_object());
}

#[tokio::test]
async fn a_job_on_data_outside_the_joint_limits_succeeds_with_warnings() {
    // csv_3d draws every joint in +-60 degrees: HP20D's joint 5 stops at -50.
    let app = spawn_app().await;
    let id = app.dataset(&crate::helpers::csv_3d(40)).await;
    let job = app
        .submit(json!({"dataset_id": id, "robot": "HP20D", "model": "dh-"}))
        .await;
    let done = app.wait_finished(&job).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let warnings = done["result"]["warnings"].as_array().unwrap();
    assert!(
        warnings[0].as_str().unwrap().contains("joint 5 reads"),
        "{warnings:?}"
    );
    // The calibrated robot file keeps the limits (they are the controller's, on readings).
    assert_eq!(
        done["result"]["calibrated_robot"]["limits"][4],
        json!([-50.0, 230.0])
    );
    // The same robot without limits: no warnings.
    let mut spec = serde_json::to_value(find_preset("HP20D").unwrap().to_spec()).unwrap();
    spec.as_object_mut().unwrap().remove("limits");
    spec["name"] = json!("free arm");
    let job = app
        .submit(json!({"dataset_id": id, "robot": spec, "model": "dh-"}))
        .await;
    let done = app.wait_finished(&job).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert!(
        done["result"]["warnings"].is_null(),
        "{}",
        done["result"]["warnings"]
    );
}

/// A plan above the synchronous limit is queued as a plan job: 202 with the job's Location,
/// run by the workers, its result the body a small plan gets. Queuing is a write: a viewer is
/// refused (and audited), the operator's request is audited as `plan.create`.
#[tokio::test]
async fn a_plan_above_the_synchronous_limit_runs_as_a_job() {
    const BOOT: &str = "plan-jobs-bootstrap-token";
    let app = spawn_app_with(|a| a.token = Some(BOOT.into())).await;
    let viewer = add_user(&app, BOOT, "vic", "viewer").await;
    let body = json!({"robot": "HP20D", "kind": "3d", "points": 30, "model": "dh-",
                      "candidates": 14000, "seed": 3});
    let resp = app
        .client
        .post(app.url("/api/plans"))
        .bearer_auth(&viewer)
        .json(&body)
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 403);
    let e = error_of(resp).await;
    assert!(
        e.contains("runs as a job") && e.contains("operator role"),
        "{e}"
    );

    let resp = app.post_json("/api/plans", &body).await;
    assert_eq!(resp.status(), 202);
    let location = resp.headers()["location"].to_str().unwrap().to_owned();
    let id = id_of(&resp.json().await.unwrap());
    assert_eq!(location, format!("/api/jobs/{id}"));
    let done = app.wait_finished(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["kind"], "plan");
    assert_eq!(done["dataset_id"], Value::Null);
    let plan = &done["result"]["plan"];
    assert_eq!(plan["points"], 30);
    assert_eq!(plan["candidates"], 14000);
    assert_eq!(plan["poses"].as_array().unwrap().len(), 30);
    assert!(plan["predicted_rms_mm"].as_f64().unwrap() < plan["random_rms_mm"].as_f64().unwrap());
    let csv = done["result"]["csv"].as_str().unwrap();
    assert_eq!(csv.lines().count(), 31);

    // The listing shows it; a calibration's follow-ups refuse it by name.
    let jobs = app.get_json("/api/jobs").await;
    assert_eq!(jobs[0]["id"], id.as_str());
    assert_eq!(jobs[0]["kind"], "plan");
    let resp = app.get(&format!("/api/jobs/{id}/export?format=csv")).await;
    assert_eq!(resp.status(), 409);
    assert!(error_of(resp).await.contains("pose plan"));
    let resp = app.get(&format!("/api/jobs/{id}/report")).await;
    assert_eq!(resp.status(), 409);

    let audit = app.get_json("/api/audit?action=plan.create").await;
    let entries = audit.as_array().unwrap();
    assert_eq!(entries.len(), 2, "{audit}");
    assert!(
        entries
            .iter()
            .any(|e| e["outcome"] == "refused" && e["actor"] == "vic")
    );
    assert!(
        entries
            .iter()
            .any(|e| e["outcome"] == "ok" && e["resource"] == format!("job {id}").as_str()),
        "{audit}"
    );
    // A plan answered at once stores nothing and is not audited.
    let small = json!({"robot": "HP20D", "kind": "3d", "points": 20, "model": "dh-",
                       "candidates": 500});
    assert_eq!(app.post_json("/api/plans", &small).await.status(), 200);
    let audit = app.get_json("/api/audit?action=plan.create").await;
    assert_eq!(audit.as_array().unwrap().len(), 2);
}

/// A plan job stops when cancelled, as a calibration does.
#[tokio::test]
async fn a_plan_job_can_be_cancelled() {
    let app = spawn_app().await;
    let body = json!({"robot": "HP20D", "kind": "3d", "points": 400, "model": "dh-",
                      "calibrate_tool": true, "candidates": 50000, "curve": true});
    let resp = app.post_json("/api/plans", &body).await;
    assert_eq!(resp.status(), 202);
    let id = id_of(&resp.json().await.unwrap());
    app.wait_status(&id, "running").await;
    let resp = app
        .post_json(&format!("/api/jobs/{id}/cancel"), &json!({}))
        .await;
    assert_eq!(resp.status(), 200);
    let done = app.wait_finished(&id).await;
    assert_eq!(done["status"], "cancelled", "{done}");
}
