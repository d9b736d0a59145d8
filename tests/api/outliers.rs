//! The outlier screen and `drop_outliers` through the API.

use crate::helpers::{csv_3d, error_of, job, spawn_app, with_cell};
use serde_json::json;

/// 40 rows of the nominal HP20D with the x of file line 10 moved by 3 mm.
fn csv_with_a_bad_row() -> String {
    let csv = csv_3d(40);
    let x: f64 = csv
        .lines()
        .nth(9)
        .unwrap()
        .split(',')
        .nth(6)
        .unwrap()
        .parse()
        .unwrap();
    with_cell(&csv, 9, 6, &format!("{:.4}", x + 3.0))
}

#[tokio::test]
async fn a_stage2_result_lists_the_suspected_row_by_its_file_line() {
    let app = spawn_app().await;
    let id = app.dataset(&csv_with_a_bad_row()).await;
    let done = app
        .wait_finished(app.submit(job(&id, json!({}))).await)
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let r = &done["result"];
    assert_eq!(
        r["outliers"].as_array().unwrap().len(),
        1,
        "{}",
        r["outliers"]
    );
    assert_eq!(r["outliers"][0]["line"], 10);
    assert!(r["outliers"][0]["residual_mm"].as_f64().unwrap() > 1.0);
    assert_eq!(r["dropped_lines"], json!([]));
    assert_eq!(r["drop_outliers"], false);
    assert_eq!(r["points"], 40);
    assert!(
        r["outlier_screen"]["rule"]
            .as_str()
            .unwrap()
            .contains("median absolute deviation")
    );
}

#[tokio::test]
async fn drop_outliers_refits_without_them_and_keeps_the_first_fit() {
    let app = spawn_app().await;
    let id = app.dataset(&csv_with_a_bad_row()).await;
    let done = app
        .wait_finished(app.submit(job(&id, json!({"drop_outliers": true}))).await)
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let r = &done["result"];
    assert_eq!(r["dropped_lines"], json!([10]));
    assert_eq!(r["outliers"][0]["line"], 10);
    assert_eq!(r["points"], 39);
    let first = &r["outlier_screen"]["first_fit"];
    assert_eq!(first["points"], 40);
    let (before, after) = (
        first["rms_after_mm"].as_f64().unwrap(),
        r["rms_after_mm"].as_f64().unwrap(),
    );
    assert!(after < before / 10.0, "RMS {before} -> {after}");
    let changes = first["changes"].as_array().unwrap();
    assert_eq!(changes.len(), r["parameters"].as_array().unwrap().len());
}

#[tokio::test]
async fn drop_outliers_must_be_a_boolean_and_needs_stage_2() {
    let app = spawn_app().await;
    let id = app.dataset(&csv_3d(40)).await;
    let resp = app
        .post_json("/api/jobs", &job(&id, json!({"drop_outliers": "yes"})))
        .await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("drop_outliers"));
    let resp = app
        .post_json(
            "/api/jobs",
            &job(&id, json!({"drop_outliers": true, "stage": "assess"})),
        )
        .await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("Stage 2"));
}
