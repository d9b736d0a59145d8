//! `POST /api/jobs/{id}/predict`: the job's whole calibrated model at joint readings.

use crate::helpers::{csv_3d, error_of, job, spawn_app};
use kincal::calib::kinematics::tool_pose;
use kincal::calib::robots::{RobotSpec, find_preset};
use serde_json::{Value, json};

const ROWS: [[f64; 6]; 3] = [
    [10.0, 20.0, -10.0, 5.0, 30.0, 0.0],
    [-35.0, 45.0, 20.0, -60.0, -40.0, 90.0],
    [80.0, -10.0, 30.0, 120.0, 60.0, -150.0],
];

fn xyz(p: &Value) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(
        p["x"].as_f64().unwrap(),
        p["y"].as_f64().unwrap(),
        p["z"].as_f64().unwrap(),
    )
}

#[tokio::test]
async fn predict_uses_the_jobs_whole_calibrated_model_and_names_bad_rows() {
    let app = spawn_app().await;
    // A robot with compliance and a harmonic the calibration keeps: the calibrated robot
    // carries them, and predict must apply them.
    let mut spec = find_preset("HP20D").unwrap().to_spec();
    spec.nongeometric = [("c2".to_string(), 3.0), ("h1_s1".to_string(), 0.01)].into();
    let ds = app.dataset(&csv_3d(40)).await;
    let id = app
        .submit(job(
            &ds,
            json!({ "robot": serde_json::to_value(&spec).unwrap() }),
        ))
        .await;
    let done = app.wait_finished(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let path = format!("/api/jobs/{id}/predict");
    let resp = app
        .post_json(&path, &json!({ "joints": ROWS, "orientation": true }))
        .await;
    assert_eq!(resp.status(), 200);
    let v: Value = resp.json().await.unwrap();
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    let cal: RobotSpec =
        serde_json::from_value(done["result"]["calibrated_robot"].clone()).unwrap();
    assert!(
        cal.nongeometric.contains_key("c2"),
        "{:?}",
        cal.nongeometric
    );
    let whole = cal.to_robot().unwrap();
    let mut plain = whole.clone();
    plain.joint_errors.clear();
    for (p, q) in points.iter().zip(ROWS) {
        let q: Vec<f64> = q.iter().map(|v| v.to_radians()).collect();
        let (_, want) = tool_pose(&whole.geometry(), &q);
        let (_, geometric) = tool_pose(&plain.geometry(), &q);
        assert!((xyz(p) - want).norm() < 1e-9, "{p} vs {want}");
        assert!((xyz(p) - geometric).norm() > 0.05, "the joint errors count");
        assert!(p["rx"].is_f64() && p["rz"].is_f64(), "{p}");
    }
    let plain_resp = app.post_json(&path, &json!({ "joints": [ROWS[0]] })).await;
    let pv: Value = plain_resp.json().await.unwrap();
    assert!(pv["points"][0].get("rx").is_none(), "{pv}");

    let short = app
        .post_json(&path, &json!({ "joints": [ROWS[0], [1, 2, 3]] }))
        .await;
    assert_eq!(short.status(), 422);
    let msg = error_of(short).await;
    assert!(msg.contains("row 2 has 3 joint values"), "{msg}");
    let wild = app
        .post_json(&path, &json!({ "joints": [[0, 0, 0, 0, 1e9, 0]] }))
        .await;
    assert_eq!(wild.status(), 422);
    let msg = error_of(wild).await;
    assert!(msg.contains("row 1: q5") && msg.contains("3600"), "{msg}");
    let empty = app.post_json(&path, &json!({ "joints": [] })).await;
    assert_eq!(empty.status(), 422);
    let many = vec![ROWS[0]; 10_001];
    let big = app.post_json(&path, &json!({ "joints": many })).await;
    assert_eq!(big.status(), 413);
    assert!(error_of(big).await.contains("10000"));
    let unknown = app
        .post_json(&path, &json!({ "joints": [ROWS[0]], "extra": 1 }))
        .await;
    assert_eq!(unknown.status(), 422);
    let missing = uuid::Uuid::now_v7();
    let resp = app
        .post_json(
            &format!("/api/jobs/{missing}/predict"),
            &json!({ "joints": [ROWS[0]] }),
        )
        .await;
    assert_eq!(resp.status(), 404);
}

#[tokio::test]
async fn predict_needs_a_succeeded_stage_two_job() {
    let app = spawn_app().await;
    let ds = app.dataset(&csv_3d(40)).await;
    let id = app
        .submit(job(
            &ds,
            json!({ "stage": "assess", "starts": 4, "seed": 1 }),
        ))
        .await;
    app.wait_finished(&id).await;
    let resp = app
        .post_json(
            &format!("/api/jobs/{id}/predict"),
            &json!({ "joints": [ROWS[0]] }),
        )
        .await;
    assert_eq!(resp.status(), 409);
    assert!(error_of(resp).await.contains("Stage 1"));
}
