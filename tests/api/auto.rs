//! `model: auto` and `objective: positions` through the API.

use crate::helpers::{csv_3d, error_of, job, spawn_app};
use serde_json::json;

#[tokio::test]
async fn auto_job_lists_its_candidates_and_the_choice() {
    let app = spawn_app().await;
    let id = app.dataset(&csv_3d(40)).await;
    let jid = app.submit(job(&id, json!({ "model": "auto" }))).await;
    let done = app.wait_finished(&jid).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let r = &done["result"];
    assert_eq!(r["model"], "auto");
    assert_eq!(r["objective"], "positions");
    let a = &r["auto"];
    let names: Vec<&str> = a["candidates"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    for n in ["dh--", "dh-", "identifiable", "nominal"] {
        assert!(names.contains(&n), "{n} missing from {names:?}");
    }
    assert!(names.contains(&a["chosen"].as_str().unwrap()));
    assert_eq!(a["folds"], 5);
    assert!(a["reason"].as_str().unwrap().contains("cross-validated"));
    let chosen: Vec<&str> = a["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let estimated: Vec<&str> = r["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert_eq!(chosen, estimated);
    // Positions fit the device frame: six named values.
    assert_eq!(r["frame"]["values"].as_array().unwrap().len(), 6);
}

#[tokio::test]
async fn positions_objective_and_refusals() {
    let app = spawn_app().await;
    let id = app.dataset(&csv_3d(40)).await;
    let jid = app
        .submit(job(
            &id,
            json!({ "objective": "positions", "calibrate_tool": true }),
        ))
        .await;
    let done = app.wait_finished(&jid).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["result"]["objective"], "positions");
    assert!(done["result"]["rms_after_mm"].as_f64().unwrap() < 1e-3);
    let before = app.job_count().await;
    let resp = app
        .post_json("/api/jobs", &job(&id, json!({ "objective": "angles" })))
        .await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("unknown objective 'angles'"));
    let resp = app
        .post_json(
            "/api/jobs",
            &job(&id, json!({ "model": "auto", "stage": "assess" })),
        )
        .await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("model auto"));
    assert_eq!(app.job_count().await, before, "refused jobs are not stored");
}
