//! 6D data through the API: an upload with orientation columns is parsed by the server (and a
//! partial orientation refused with its line and column), and a job fits it.

use crate::helpers::{csv_3d, error_of, spawn_app};
use kincal::calib::kinematics::{Frames, frames_into, tool_rotation};
use kincal::calib::robots::find_preset;
use serde_json::{Value, json};

/// `csv_3d`'s rows with the nominal HP20D's tool frame as a quaternion `qw,qx,qy,qz`.
fn csv_6d(rows: usize) -> String {
    let geo = find_preset("HP20D").unwrap().geometry();
    let mut f = Frames::with_joints(6);
    let mut out = String::new();
    for (i, line) in csv_3d(rows).lines().enumerate() {
        if i == 0 {
            out += &format!("{line},qw,qx,qy,qz\n");
            continue;
        }
        let q: Vec<f64> = line
            .split(',')
            .take(6)
            .map(|v| v.parse::<f64>().unwrap().to_radians())
            .collect();
        frames_into(&geo, &q, &mut f);
        let r = nalgebra::Rotation3::from_matrix_unchecked(tool_rotation(&f, 6, &geo.tool()));
        let u = nalgebra::UnitQuaternion::from_rotation_matrix(&r);
        out += &format!("{line},{},{},{},{}\n", u.w, u.i, u.j, u.k);
    }
    out
}

#[tokio::test]
async fn a_6d_upload_is_parsed_by_the_server_and_a_job_fits_its_orientations() {
    let app = spawn_app().await;
    let csv = csv_6d(40);
    let broken = csv
        .lines()
        .enumerate()
        .map(|(i, l)| {
            if i == 3 {
                let mut cells: Vec<&str> = l.split(',').collect();
                cells[10] = "";
                cells.join(",")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let resp = app.upload_csv(&broken).await;
    assert_eq!(resp.status(), 422);
    let e = error_of(resp).await;
    assert!(
        e.contains("line 4, column 11") && e.contains("'qx' is empty"),
        "{e}"
    );
    let id = app.dataset(&csv).await;
    let resp = app
        .post_json(
            "/api/jobs",
            &json!({"dataset_id": id, "robot": "HP20D", "model": "dh-", "calibrate_tool": true,
                    "orientation_noise_deg": 0.02}),
        )
        .await;
    assert_eq!(resp.status(), 202);
    let body: Value = resp.json().await.unwrap();
    let done = app
        .wait_finished(body["id"].as_str().unwrap().to_owned())
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let r = &done["result"];
    assert_eq!(r["objective"], "positions");
    assert_eq!(r["orientation_fit"]["rows"], 40);
    assert!(
        r["orientation_fit"]["rms_after_deg"].as_f64().unwrap() < 1e-3,
        "{r}"
    );
    let names: Vec<&str> = r["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    assert!(names.contains(&"tool_rx"), "{names:?}");
}
