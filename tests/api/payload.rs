//! `payload` of `POST /api/jobs`: checked by field, and carried into the calibrated robot.

use crate::helpers::{csv_3d, error_of, job, spawn_app};
use serde_json::json;

#[tokio::test]
async fn a_jobs_payload_is_checked_and_kept_with_the_calibrated_robot() {
    let app = spawn_app().await;
    let ds = app.dataset(&csv_3d(40)).await;
    for (payload, words) in [
        (
            json!({ "mass_kg": -2.0 }),
            "payload mass_kg must not be negative",
        ),
        (json!({ "mass_kg": 2.0, "x": 1e7 }), "payload x"),
        (
            json!({ "mass_kg": 2.0, "colour": "red" }),
            "unknown field `colour`",
        ),
        (json!({ "z": 10.0 }), "mass_kg"),
    ] {
        let resp = app
            .post_json("/api/jobs", &job(&ds, json!({ "payload": payload })))
            .await;
        assert_eq!(resp.status(), 422, "{payload}");
        let msg = error_of(resp).await;
        assert!(msg.contains(words), "{payload}: {msg}");
    }
    let payload = json!({ "mass_kg": 4.5, "x": 0.0, "y": 10.0, "z": 90.0 });
    let id = app.submit(job(&ds, json!({ "payload": payload }))).await;
    let done = app.wait_finished(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["request"]["payload"], payload);
    assert_eq!(done["result"]["calibrated_robot"]["payload"], payload);
}
