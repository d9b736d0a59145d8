//! Export, target correction, validation and the report of a finished job.

use crate::helpers::{TestApp, csv_3d, error_of, job, spawn_app};
use serde_json::{Value, json};

async fn finished_stage2(app: &TestApp) -> (String, String) {
    let ds = app.dataset(&csv_3d(40)).await;
    let id = app
        .submit(job(&ds, json!({ "calibrate_tool": true })))
        .await;
    let done = app.wait_finished(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    (id, ds)
}

#[tokio::test]
async fn export_gives_the_dh_table_csv_and_urdf_of_a_finished_job() {
    let app = spawn_app().await;
    let (id, _) = finished_stage2(&app).await;
    let table = app
        .get_json(&format!("/api/jobs/{id}/export?format=json"))
        .await;
    assert_eq!(table["robot"], "HP20D");
    assert_eq!(table["joints"].as_array().unwrap().len(), 6);
    let csv = app.get(&format!("/api/jobs/{id}/export?format=csv")).await;
    assert_eq!(csv.status(), 200);
    assert!(
        csv.text()
            .await
            .unwrap()
            .starts_with("parameter,unit,nominal,calibrated,delta")
    );
    let urdf = app.get(&format!("/api/jobs/{id}/export?format=urdf")).await;
    assert_eq!(urdf.headers()["content-type"], "application/xml");
    assert!(
        urdf.text()
            .await
            .unwrap()
            .contains("<robot name=\"HP20D_calibrated\">")
    );
    let pulses = app
        .get(&format!("/api/jobs/{id}/export?format=pulses"))
        .await;
    assert_eq!(pulses.status(), 422, "HP20D has no axis resolutions");
    assert!(error_of(pulses).await.contains("pulses_per_rev"));
    let bad = app.get(&format!("/api/jobs/{id}/export?format=step")).await;
    assert_eq!(bad.status(), 400);
    assert_eq!(app.get("/api/jobs/999/export").await.status(), 404);
}

#[tokio::test]
async fn correct_and_validate_use_the_stored_result() {
    let app = spawn_app().await;
    let (id, ds) = finished_stage2(&app).await;
    let body = json!({ "targets": [ { "x": 900.0, "y": 100.0, "z": 700.0 }, { "q": [10, 20, -10, 5, 30, 0] } ] });
    let resp = app
        .post_json(&format!("/api/jobs/{id}/correct"), &body)
        .await;
    assert_eq!(resp.status(), 200);
    let v: Value = resp.json().await.unwrap();
    for c in v["corrections"].as_array().unwrap() {
        assert!(c["position_error_mm"].as_f64().unwrap() < 0.05, "{c}");
    }
    let bad = app
        .post_json(
            &format!("/api/jobs/{id}/correct"),
            &json!({ "targets": [ { "x": 1.0 } ] }),
        )
        .await;
    assert_eq!(bad.status(), 422);
    assert!(error_of(bad).await.contains("target 1"));
    let resp = app
        .post_json(
            &format!("/api/jobs/{id}/validate"),
            &json!({ "dataset_id": ds }),
        )
        .await;
    assert_eq!(resp.status(), 200);
    let v: Value = resp.json().await.unwrap();
    assert_eq!(v["kind"], "3d");
    assert!(v["calibrated"]["rms"].as_f64() < v["nominal"]["rms"].as_f64());
    let missing = app
        .post_json(
            &format!("/api/jobs/{id}/validate"),
            &json!({ "dataset_id": 77 }),
        )
        .await;
    assert_eq!(missing.status(), 422);
}

/// A small Stage 1 job, finished; its id.
async fn finished_stage_one(app: &crate::helpers::TestApp) -> String {
    let ds = app.dataset(&csv_3d(40)).await;
    let id = app
        .submit(job(
            &ds,
            json!({ "stage": "assess", "starts": 4, "seed": 1 }),
        ))
        .await;
    app.wait_finished(&id).await;
    id
}

#[tokio::test]
async fn a_stage_one_job_has_a_report_but_no_export() {
    let app = spawn_app().await;
    let id = finished_stage_one(&app).await;
    let resp = app.get(&format!("/api/jobs/{id}/export")).await;
    assert_eq!(resp.status(), 409);
    assert!(error_of(resp).await.contains("Stage 1"));
    let report = app.get(&format!("/api/jobs/{id}/report")).await;
    assert_eq!(report.status(), 200);
    let html = report.text().await.unwrap();
    assert!(html.contains("Stage 1: relevance assessment") && html.contains("<svg"));
}

/// The joint readings of a CSV made by `csv_3d` (its first six columns), row by row.
fn joints_of(csv: &str) -> Vec<Vec<f64>> {
    csv.lines()
        .skip(1)
        .map(|l| l.split(',').take(6).map(|v| v.parse().unwrap()).collect())
        .collect()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[tokio::test]
async fn joint_residuals_pair_each_held_out_point_with_its_joint_readings() {
    let app = spawn_app().await;
    let (cal, val) = (csv_3d(40), csv_3d(25));
    let ds = app.dataset(&cal).await;
    let vs = app.dataset(&val).await;
    let id = app
        .submit(job(&ds, json!({ "validation_dataset_id": vs })))
        .await;
    let done = app.wait_finished(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let r = app
        .get_json(&format!("/api/jobs/{id}/joint-residuals"))
        .await;
    assert_eq!(r["points_from"], "held_out", "{r}");
    assert_eq!(r["joints"], 6);
    let held_out = floats(&done["result"]["validation"]["calibrated"]["errors"]);
    assert_eq!(floats(&r["residuals_mm"]), held_out);
    let q: Vec<Vec<f64>> = r["q_deg"].as_array().unwrap().iter().map(floats).collect();
    assert_eq!(q, joints_of(&val));
    let r2 = floats(&r["r2"]);
    assert_eq!(r2.len(), 6);
    assert!(r2.iter().all(|v| (0.0..=1.0).contains(v)), "{r2:?}");
}

#[tokio::test]
async fn joint_residuals_without_held_out_data_are_the_calibration_points() {
    let app = spawn_app().await;
    let cal = csv_3d(40);
    let ds = app.dataset(&cal).await;
    let id = app.submit(job(&ds, json!({}))).await;
    let done = app.wait_finished(&id).await;
    let r = app
        .get_json(&format!("/api/jobs/{id}/joint-residuals"))
        .await;
    assert_eq!(r["points_from"], "calibration", "{r}");
    assert_eq!(
        floats(&r["residuals_mm"]),
        floats(&done["result"]["point_residuals_after_mm"])
    );
    let q: Vec<Vec<f64>> = r["q_deg"].as_array().unwrap().iter().map(floats).collect();
    assert_eq!(q, joints_of(&cal));
    // Once the data is deleted the readings are gone: 404, saying so.
    assert_eq!(
        app.delete(&format!("/api/datasets/{ds}")).await.status(),
        204
    );
    let gone = app.get(&format!("/api/jobs/{id}/joint-residuals")).await;
    assert_eq!(gone.status(), 404);
    assert!(error_of(gone).await.contains("deleted"));
}

#[tokio::test]
async fn joint_residuals_need_a_succeeded_stage_two_job() {
    let app = spawn_app().await;
    let id = finished_stage_one(&app).await;
    let resp = app.get(&format!("/api/jobs/{id}/joint-residuals")).await;
    assert_eq!(resp.status(), 409);
    assert!(error_of(resp).await.contains("Stage 1"));
    let unknown = uuid::Uuid::now_v7();
    let resp = app
        .get(&format!("/api/jobs/{unknown}/joint-residuals"))
        .await;
    assert_eq!(resp.status(), 404);
}
