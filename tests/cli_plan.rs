//! `kincal plan` as scripts call it, and the joint limits' warnings in `kincal calibrate`.

use serde_json::Value;
use std::process::{Command, Output};

fn kincal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(args)
        .output()
        .unwrap()
}

fn plan_json(extra: &[&str], out: &std::path::Path) -> (Value, Vec<Vec<f64>>, String) {
    let mut args = vec!["plan", "--json", "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    let o = kincal(&args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let doc: Value = serde_json::from_slice(&o.stdout).unwrap();
    let text = std::fs::read_to_string(out).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().to_string();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (doc, rows, header)
}

fn refused(args: &[&str]) -> String {
    let o = kincal(args);
    assert!(!o.status.success(), "{args:?} should fail");
    assert!(o.stdout.is_empty());
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// HP20D's published ranges (robots.rs), degrees.
const HP20D: [[f64; 2]; 6] = [
    [-180.0, 180.0],
    [-110.0, 155.0],
    [-165.0, 255.0],
    [-200.0, 200.0],
    [-50.0, 230.0],
    [-360.0, 360.0],
];

#[test]
fn plan_writes_n_poses_in_degrees_within_the_robots_limits() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("poses.csv");
    let (doc, rows, header) = plan_json(
        &[
            "--robot",
            "HP20D",
            "--kind",
            "3d",
            "--points",
            "24",
            "--model",
            "dh-",
            "--calibrate-tool",
        ],
        &out,
    );
    assert_eq!(header, "q1,q2,q3,q4,q5,q6");
    assert_eq!(rows.len(), 24);
    assert_eq!(doc["points"], 24);
    for r in &rows {
        for (v, [lo, hi]) in r.iter().zip(HP20D) {
            assert!(*v >= lo - 1e-6 && *v <= hi + 1e-6, "{r:?}");
        }
    }
    let planned = doc["predicted_rms_mm"].as_f64().unwrap();
    let random = doc["random_rms_mm"].as_f64().unwrap();
    assert!(planned > 0.0 && planned < random, "{planned} vs {random}");
    assert_eq!(doc["noise_mm"], 0.02);
    let params = doc["params"].as_array().unwrap();
    assert_eq!(params.len(), 11);
    assert!(params.iter().all(|p| p["planned"].as_f64().unwrap() > 0.0));
    assert!(doc["warnings"].as_array().unwrap().is_empty());
}

#[test]
fn plan_keeps_a_narrowed_joint_and_the_tool_point_box() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("poses.csv");
    let (doc, rows, _) = plan_json(
        &[
            "--robot",
            "MH6",
            "--kind",
            "3d",
            "--points",
            "30",
            "--model",
            "dh--",
            "--limit",
            "q2=-30:40",
            "--workspace=-1500:1500,-1500:1500,0:2000",
        ],
        &out,
    );
    for r in &rows {
        assert!(r[1] >= -30.0 - 1e-6 && r[1] <= 40.0 + 1e-6, "{r:?}");
    }
    for p in doc["tool_points"].as_array().unwrap() {
        let z = p[2].as_f64().unwrap();
        assert!((0.0..=2000.0).contains(&z), "{p}");
    }
    assert_eq!(doc["limits"][1], serde_json::json!([-30.0, 40.0]));
}

#[test]
fn plan_auto_finds_the_fewest_points_for_a_target_and_says_when_it_cannot() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("poses.csv");
    let base = [
        "--robot",
        "HP20D",
        "--kind",
        "3d",
        "--model",
        "dh-",
        "--calibrate-tool",
        "--points",
        "auto",
    ];
    let mut args = base.to_vec();
    args.extend(["--target-um", "12", "--curve"]);
    let (doc, rows, _) = plan_json(&args, &out);
    let n = doc["points"].as_u64().unwrap() as usize;
    assert_eq!(rows.len(), n);
    assert!(
        n > 22,
        "12 um needs more than the 22 minimum poses, got {n}"
    );
    assert!(doc["predicted_rms_mm"].as_f64().unwrap() <= 0.012);
    assert_eq!(doc["target_reached"], true);
    // The predicted error falls with N.
    let curve = doc["curve"].as_array().unwrap();
    assert!(curve.len() >= 5);
    let first = curve[0]["planned_mm"].as_f64().unwrap();
    let last = curve.last().unwrap()["planned_mm"].as_f64().unwrap();
    assert!(last < first);

    let mut args = base.to_vec();
    args.extend(["--target-um", "0.5", "--max-points", "40"]);
    let (doc, rows, _) = plan_json(&args, &out);
    assert_eq!(doc["target_reached"], false);
    assert_eq!(rows.len(), 40);
    assert!(doc["warnings"][0].as_str().unwrap().contains("not reached"));
}

#[test]
fn plan_1d_proposes_an_encoder_clear_of_every_tool_point() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("poses.csv");
    let (doc, _, _) = plan_json(
        &[
            "--robot", "MH5-Hi", "--kind", "1d", "--points", "32", "--model", "dh-",
        ],
        &out,
    );
    let e = &doc["encoder"];
    assert_eq!(e["proposed"], true);
    let (x, y, z) = (
        e["x"].as_f64().unwrap(),
        e["y"].as_f64().unwrap(),
        e["z"].as_f64().unwrap(),
    );
    for p in doc["tool_points"].as_array().unwrap() {
        let d = ((p[0].as_f64().unwrap() - x).powi(2)
            + (p[1].as_f64().unwrap() - y).powi(2)
            + (p[2].as_f64().unwrap() - z).powi(2))
        .sqrt();
        assert!(d >= 150.0, "encoder {d} mm from a tool point");
    }
    // A given encoder is used as given.
    let (doc, _, _) = plan_json(
        &[
            "--robot",
            "MH5-Hi",
            "--kind",
            "1d",
            "--points",
            "32",
            "--model",
            "dh-",
            "--encoder",
            "0,500,0",
        ],
        &out,
    );
    assert_eq!(doc["encoder"]["proposed"], false);
    assert_eq!(doc["encoder"]["y"], 500.0);
}

#[test]
fn plan_refuses_what_it_cannot_do_with_a_reason() {
    let out = std::env::temp_dir().join("kincal-plan-refused.csv");
    let o = out.to_str().unwrap();
    let e = refused(&[
        "plan", "--robot", "HP20D", "--kind", "3d", "--points", "10", "--model", "dh-", "--out", o,
    ]);
    assert!(e.contains("too few") && e.contains("at least 20"), "{e}");
    let e = refused(&[
        "plan", "--robot", "HP20D", "--kind", "3d", "--points", "30", "--model", "dh-", "--limit",
        "q9=0:10", "--out", o,
    ]);
    assert!(e.contains("unknown joint 'q9'"), "{e}");
    let e = refused(&[
        "plan", "--robot", "HP20D", "--kind", "3d", "--points", "auto", "--model", "dh-", "--out",
        o,
    ]);
    assert!(e.contains("--target-um"), "{e}");
    let e = refused(&[
        "plan",
        "--robot",
        "HP20D",
        "--kind",
        "3d",
        "--points",
        "30",
        "--model",
        "dh-",
        "--workspace=5000:6000,0:1,0:1",
        "--out",
        o,
    ]);
    assert!(e.contains("workspace box"), "{e}");
    let e = refused(&[
        "plan", "--robot", "HP20D", "--kind", "2d", "--points", "30", "--model", "dh-", "--out", o,
    ]);
    assert!(e.contains("unknown kind"), "{e}");
    let e = refused(&[
        "plan",
        "--robot",
        "HP20D",
        "--kind",
        "3d",
        "--points",
        "30",
        "--params",
        "theta1,a2",
        "--out",
        o,
    ]);
    assert!(e.contains("theta1 cannot be identified"), "{e}");
}

#[test]
fn calibrate_warns_about_rows_outside_the_joint_limits_but_calibrates() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    // simulate keeps every joint within the limits; one reading is then moved past
    // HP20D's joint 5 stop at -50 degrees, as a controller log with a wrong column would be.
    let o = kincal(&[
        "simulate", "--robot", "HP20D", "--kind", "3d", "--points", "40", "--out", d,
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let data = dir.path().join("calibration.csv");
    let text = std::fs::read_to_string(&data).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let row = lines
        .iter()
        .position(|l| {
            l.split(',')
                .next()
                .is_some_and(|f| f.trim().parse::<f64>().is_ok())
        })
        .expect("a data row");
    let mut fields: Vec<String> = lines[row].split(',').map(str::to_string).collect();
    fields[4] = "-80".to_string();
    lines[row] = fields.join(",");
    std::fs::write(&data, lines.join("\n") + "\n").unwrap();
    let o = kincal(&[
        "calibrate",
        "--robot",
        "HP20D",
        "--data",
        data.to_str().unwrap(),
        "--model",
        "dh-",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("warning: calibration data line"), "{err}");
    assert!(err.contains("outside robot HP20D's limits"), "{err}");
    let doc: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(!doc["warnings"].as_array().unwrap().is_empty());
}
