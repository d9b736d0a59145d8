//! `kincal predict`: the whole model's tool poses for a file of joint readings.

use super::{kincal, ok_json, refused};
use kincal::calib::kinematics::tool_pose;
use kincal::calib::robots::{MassSpec, RobotSpec, find_preset};
use serde_json::Value;
use std::path::Path;

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_owned()
}

const JOINTS: &str =
    "q1,q2,q3,q4,q5,q6\n10,20,-10,5,30,0\n-35,45,20,-60,-40,90\n80,-10,30,120,60,-150\n";

fn rows() -> Vec<Vec<f64>> {
    JOINTS
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect()
}

/// HP20D as a calibrated robot file: a changed length, compliance, harmonics and a payload.
fn calibrated_spec() -> RobotSpec {
    let mut spec = find_preset("HP20D").unwrap().to_spec();
    spec.joints[2].a += 0.3;
    spec.nongeometric = [
        ("c2", 3.0),
        ("c3", -2.0),
        ("h1_s1", 0.01),
        ("h3_c2", -0.015),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    spec.payload = Some(MassSpec {
        mass_kg: 10.0,
        x: 0.0,
        y: 0.0,
        z: 100.0,
    });
    spec
}

fn xyz(p: &Value) -> nalgebra::Vector3<f64> {
    nalgebra::Vector3::new(
        p["x"].as_f64().unwrap(),
        p["y"].as_f64().unwrap(),
        p["z"].as_f64().unwrap(),
    )
}

#[test]
fn predict_gives_the_whole_models_tool_points_of_a_robot_file() {
    let dir = tempfile::tempdir().unwrap();
    let spec = calibrated_spec();
    let file = write(
        dir.path(),
        "cal.json",
        &serde_json::to_string(&spec).unwrap(),
    );
    let joints = write(dir.path(), "q.csv", JOINTS);
    let v = ok_json(&[
        "predict",
        "--robot-file",
        &file,
        "--joints",
        &joints,
        "--json",
    ]);
    let points = v["points"].as_array().unwrap();
    assert_eq!(points.len(), 3);
    assert!(points[0].get("rx").is_none(), "no orientation unless asked");
    let whole = spec.to_robot().unwrap();
    let mut plain = whole.clone();
    plain.joint_errors.clear();
    for (p, q) in points.iter().zip(rows()) {
        let q: Vec<f64> = q.iter().map(|v| v.to_radians()).collect();
        let (_, want) = tool_pose(&whole.geometry(), &q);
        let (_, geometric) = tool_pose(&plain.geometry(), &q);
        assert!((xyz(p) - want).norm() < 1e-9, "{p} vs {want}");
        assert!((xyz(p) - geometric).norm() > 0.05, "the joint errors count");
    }
    // Radians, semicolons, other columns and the orientation.
    let rad: String = std::iter::once("pose;q1;q2;q3;q4;q5;q6;x\n".to_string())
        .chain(rows().iter().map(|r| {
            let r: Vec<String> = r.iter().map(|v| v.to_radians().to_string()).collect();
            format!("a;{};0\n", r.join(";"))
        }))
        .collect();
    let rad = write(dir.path(), "rad.csv", &rad);
    let o = ok_json(&[
        "predict",
        "--robot-file",
        &file,
        "--joints",
        &rad,
        "--angle-unit",
        "rad",
        "--orientation",
        "--json",
    ]);
    for (a, b) in o["points"].as_array().unwrap().iter().zip(points) {
        assert!((xyz(a) - xyz(b)).norm() < 1e-9);
        assert!(
            a["rx"].is_f64() && a["ry"].is_f64() && a["rz"].is_f64(),
            "{a}"
        );
    }
    let table = kincal(&[
        "predict",
        "--robot-file",
        &file,
        "--joints",
        &joints,
        "--orientation",
    ]);
    assert!(table.status.success());
    let text = String::from_utf8_lossy(&table.stdout);
    assert!(text.contains("x mm") && text.contains("rz deg"), "{text}");
    assert_eq!(text.lines().count(), 4, "{text}");
    let x0 = format!("{:.4}", points[0]["x"].as_f64().unwrap());
    assert!(text.lines().nth(1).unwrap().contains(&x0), "{text}");
}

#[test]
fn predict_with_a_result_uses_its_calibrated_robot_and_refuses_bad_rows() {
    let fixtures = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/results");
    let stage2 = format!("{fixtures}/stage2_3d.json");
    let dir = tempfile::tempdir().unwrap();
    let joints = write(dir.path(), "q.csv", JOINTS);
    let with = ok_json(&[
        "predict", "--robot", "MH5-Hi", "--result", &stage2, "--joints", &joints, "--json",
    ]);
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(&stage2).unwrap()).unwrap();
    let cal = write(dir.path(), "cal.json", &doc["calibrated_robot"].to_string());
    let same = ok_json(&[
        "predict",
        "--robot-file",
        &cal,
        "--joints",
        &joints,
        "--json",
    ]);
    let nominal = ok_json(&[
        "predict", "--robot", "MH5-Hi", "--joints", &joints, "--json",
    ]);
    let (w, s, n) = (&with["points"], &same["points"], &nominal["points"]);
    for i in 0..3 {
        assert!((xyz(&w[i]) - xyz(&s[i])).norm() < 1e-9);
        assert!((xyz(&w[i]) - xyz(&n[i])).norm() > 0.1, "calibrated differs");
    }
    let bad = write(
        dir.path(),
        "bad.csv",
        "q1,q2,q3,q4,q5,q6\n1,2,3,4,5,6\n1,2,x,4,5,6\n",
    );
    let msg = refused(&["predict", "--robot", "MH5-Hi", "--joints", &bad]);
    assert!(
        msg.contains("line 3, column 3 (q3): 'x' is not a number"),
        "{msg}"
    );
    let short = write(dir.path(), "short.csv", "q1,q2,q3\n1,2,3\n");
    let msg = refused(&["predict", "--robot", "MH5-Hi", "--joints", &short]);
    assert!(msg.contains("no column q4"), "{msg}");
    let stage1 = format!("{fixtures}/stage1.json");
    let msg = refused(&[
        "predict", "--robot", "MH5-Hi", "--result", &stage1, "--joints", &joints,
    ]);
    assert!(msg.contains("Stage 1"), "{msg}");
}
