//! The `kincal` binary as scripts call it: exact spellings, JSON shapes, refusals on stderr.

#[macro_use]
#[path = "support/shared_data.rs"]
mod shared_data;

use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

#[path = "cli/layouts.rs"]
mod layouts;
#[path = "cli/payload.rs"]
mod payload;
#[path = "cli/predict.rs"]
mod predict;
#[path = "cli/real.rs"]
mod real;

fn kincal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(args)
        .output()
        .unwrap()
}

fn ok_json(args: &[&str]) -> Value {
    let out = kincal(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

fn refused(args: &[&str]) -> String {
    let out = kincal(args);
    assert!(!out.status.success(), "{args:?} should fail");
    assert!(out.stdout.is_empty(), "nothing on stdout when refused");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn simulate(dir: &Path, robot: &str, kind: &str, points: &str) -> String {
    let out = kincal(&[
        "simulate",
        "--robot",
        robot,
        "--kind",
        kind,
        "--points",
        points,
        "--noise",
        "0.02",
        "--seed",
        "1",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    dir.join("calibration.csv").to_str().unwrap().to_string()
}

#[test]
fn robots_json_lists_the_three_presets() {
    let v = ok_json(&["robots", "--json"]);
    let names: Vec<&str> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    for want in ["HP20D", "MH5-Hi", "MH6"] {
        assert!(names.contains(&want), "{names:?}");
    }
}

#[test]
fn simulated_rows_of_both_files_are_within_the_robots_joint_limits() {
    let dir = tempfile::tempdir().unwrap();
    simulate(dir.path(), "HP20D", "3d", "5000");
    for file in ["calibration.csv", "validation.csv"] {
        let path = dir.path().join(file);
        let out = kincal(&[
            "calibrate",
            "--robot",
            "HP20D",
            "--data",
            path.to_str().unwrap(),
            "--model",
            "dh-",
            "--objective",
            "positions",
            "--json",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !err.contains("outside robot HP20D's limits"),
            "{file}: {err}"
        );
        let doc: Value = serde_json::from_slice(&out.stdout).unwrap();
        assert!(doc.get("warnings").is_none(), "{file}: {}", doc["warnings"]);
    }
}

#[test]
fn model_json_gives_table_3_2_with_reasons() {
    let v = ok_json(&[
        "model",
        "--robot",
        "hp20d",
        "--model",
        "dh-",
        "--calibrate-tool",
        "--json",
    ]);
    assert_eq!(v["robot"], "HP20D");
    assert_eq!(v["parameters"].as_array().unwrap().len(), 11);
    let frozen = v["frozen"].as_array().unwrap();
    let theta1 = frozen.iter().find(|f| f["name"] == "theta1").unwrap();
    assert!(theta1["reason"].as_str().unwrap().contains("rotation"));
}

#[test]
fn simulate_then_calibrate_recovers_the_errors_with_the_documented_json() {
    let dir = tempfile::tempdir().unwrap();
    let csv = simulate(dir.path(), "HP20D", "3d", "87");
    let v = ok_json(&[
        "calibrate",
        "--robot",
        "HP20D",
        "--data",
        &csv,
        "--model",
        "dh-",
        "--calibrate-tool",
        "--json",
    ]);
    for key in [
        "method",
        "robot",
        "solver",
        "parameters",
        "rms_before_mm",
        "rms_after_mm",
        "max_before_mm",
        "max_after_mm",
        "iterations",
        "evaluations",
        "termination",
        "converged",
        "cost_history",
        "correlation",
        "elapsed_ms",
    ] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["method"], "3d");
    assert_eq!(v["converged"], true);
    let a2 = v["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "a2")
        .unwrap();
    assert_eq!(a2["unit"], "mm");
    assert!(
        (a2["estimate"].as_f64().unwrap() - 760.971).abs() < 0.05,
        "{a2}"
    );
    let t3 = v["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "theta3")
        .unwrap();
    assert_eq!(t3["unit"], "deg");
    assert!((t3["delta"].as_f64().unwrap() - 1.001).abs() < 0.01, "{t3}");
    assert!(v["rms_after_mm"].as_f64().unwrap() < 0.05);
    let truth: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("truth.json")).unwrap())
            .unwrap();
    assert!(truth["measuring_frame"]["rotation"].is_array());
}

#[test]
fn one_d_calibration_reports_the_encoder() {
    let dir = tempfile::tempdir().unwrap();
    let csv = simulate(dir.path(), "MH6", "1d", "105");
    let v = ok_json(&[
        "calibrate",
        "--robot",
        "MH6",
        "--data",
        &csv,
        "--model",
        "dh-",
        "--json",
        "--solver",
        "lm",
    ]);
    assert_eq!(v["method"], "1d");
    let truth: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("truth.json")).unwrap())
            .unwrap();
    for k in ["x", "y", "z"] {
        let d = v["encoder"][k].as_f64().unwrap() - truth["encoder"][k].as_f64().unwrap();
        assert!(d.abs() < 0.5, "encoder {k} off by {d}");
    }
}

#[test]
fn stage_one_json_flags_parameters() {
    let dir = tempfile::tempdir().unwrap();
    let csv = simulate(dir.path(), "MH5-Hi", "3d", "71");
    let v = ok_json(&[
        "calibrate",
        "--robot",
        "MH5-Hi",
        "--data",
        &csv,
        "--params",
        "a1,a2,a3,d4,d6,theta1,theta2,theta3,theta4,theta5,theta6",
        "--stage",
        "assess",
        "--starts",
        "12",
        "--seed",
        "3",
        "--json",
    ]);
    assert_eq!(v["stage"], "assess");
    assert_eq!(v["flagged"], serde_json::json!(["theta1"]));
    assert_eq!(v["solutions"].as_array().unwrap().len(), 12);
    assert_eq!(
        v["identifiability"]["unidentifiable"],
        serde_json::json!(["theta1"])
    );
}

#[test]
fn refusals_explain_themselves_on_stderr() {
    let dir = tempfile::tempdir().unwrap();
    let csv = simulate(dir.path(), "HP20D", "3d", "30");
    let base = ["calibrate", "--robot", "HP20D", "--data", csv.as_str()];
    fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
        [base, extra].concat()
    }
    assert!(
        refused(&with(&base, &["--params", "a1,theta1"])).contains("theta1 cannot be identified")
    );
    assert!(refused(&with(&base, &["--params", "a1,tool_rx"])).contains("tool orientation"));
    assert!(refused(&with(&base, &["--params", "a1,b7"])).contains("unknown parameter 'b7'"));
    assert!(refused(&with(&base, &["--params", "a1,a1"])).contains("listed twice"));
    assert!(refused(&with(&base, &["--params", "d2,d3,a2"])).contains("linearly dependent"));
    let few = simulate(&dir.path().join("few"), "HP20D", "3d", "12");
    let msg = refused(&[
        "calibrate",
        "--robot",
        "HP20D",
        "--data",
        &few,
        "--model",
        "dh-",
        "--calibrate-tool",
    ]);
    assert!(msg.contains("too few points"), "{msg}");
    let bad = dir.path().join("bad.csv");
    std::fs::write(
        &bad,
        "q1,q2,q3,q4,q5,q6,x,y,z\n1,2,3,4,5,6,100,200,300\n1,2,3,4,5,6,100,200\n",
    )
    .unwrap();
    let msg = refused(&[
        "calibrate",
        "--robot",
        "HP20D",
        "--data",
        bad.to_str().unwrap(),
        "--model",
        "dh-",
    ]);
    assert!(msg.contains("line 3"), "{msg}");
    assert!(
        refused(&[
            "calibrate",
            "--robot",
            "KR16",
            "--data",
            &csv,
            "--model",
            "dh-"
        ])
        .contains("unknown robot")
    );
}

#[test]
fn validate_export_and_correct_work_from_a_result_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = kincal(&[
        "simulate",
        "--robot",
        "MH5-Hi",
        "--kind",
        "3d",
        "--points",
        "71",
        "--noise",
        "0",
        "--seed",
        "4",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert!(out.status.success());
    let csv = dir.path().join("calibration.csv");
    let val = dir.path().join("validation.csv");
    let v = ok_json(&[
        "calibrate",
        "--robot",
        "MH5-Hi",
        "--data",
        csv.to_str().unwrap(),
        "--model",
        "dh-",
        "--validate",
        val.to_str().unwrap(),
        "--json",
    ]);
    let before = v["validation"]["nominal"]["stats"]["mean"]
        .as_f64()
        .unwrap();
    let after = v["validation"]["calibrated"]["stats"]["mean"]
        .as_f64()
        .unwrap();
    assert!(after < 1e-6 && before > 0.1, "{before} -> {after}");
    let result = dir.path().join("result.json");
    std::fs::write(&result, serde_json::to_string(&v).unwrap()).unwrap();
    let r = result.to_str().unwrap();
    let pulses = ok_json(&[
        "export", "--robot", "MH5-Hi", "--result", r, "--format", "pulses",
    ]);
    assert!(pulses["convention"].as_str().unwrap().contains("pulses"));
    let urdf = kincal(&[
        "export", "--robot", "MH5-Hi", "--result", r, "--format", "urdf",
    ]);
    assert!(String::from_utf8_lossy(&urdf.stdout).contains("<robot name=\"MH5-Hi_calibrated\">"));
    let targets = dir.path().join("targets.csv");
    std::fs::write(
        &targets,
        "q1,q2,q3,q4,q5,q6\n10,20,-10,5,30,0\n-20,10,15,-5,-40,10\n",
    )
    .unwrap();
    let c = ok_json(&[
        "correct",
        "--robot",
        "MH5-Hi",
        "--result",
        r,
        "--targets",
        targets.to_str().unwrap(),
    ]);
    for corr in c["corrections"].as_array().unwrap() {
        assert!(corr["position_error_mm"].as_f64().unwrap() < 0.05, "{corr}");
        assert_eq!(corr["converged"], true);
    }
    let msg = refused(&[
        "export", "--robot", "HP20D", "--result", r, "--format", "pulses",
    ]);
    assert!(msg.contains("joints") || msg.contains("pulses"), "{msg}");
}

#[test]
fn export_takes_a_stored_result_and_refuses_a_stage_one_or_broken_one() {
    let fixtures = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/results");
    let stage2 = format!("{fixtures}/stage2_3d.json");
    let table = ok_json(&[
        "export", "--robot", "MH5-Hi", "--result", &stage2, "--format", "json",
    ]);
    assert_eq!(table["robot"], "MH5-Hi");
    assert_eq!(table["joints"].as_array().unwrap().len(), 6);
    let stage1 = format!("{fixtures}/stage1.json");
    let msg = refused(&[
        "export", "--robot", "MH5-Hi", "--result", &stage1, "--format", "urdf",
    ]);
    assert!(
        msg.contains("needs a Stage 2 (identify) result; Stage 1 only assesses parameters"),
        "{msg}"
    );
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("broken.json");
    let mut doc: Value = serde_json::from_str(&std::fs::read_to_string(&stage2).unwrap()).unwrap();
    doc["calibrated_robot"]["joints"] = serde_json::json!("six");
    std::fs::write(&broken, doc.to_string()).unwrap();
    let msg = refused(&[
        "export",
        "--robot",
        "MH5-Hi",
        "--result",
        broken.to_str().unwrap(),
        "--format",
        "urdf",
    ]);
    assert!(
        msg.contains("is not a kincal result") && msg.contains("invalid type: string \"six\""),
        "{msg}"
    );
}

#[test]
fn serve_refuses_a_network_address_without_a_token() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("k.db");
    let out = Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(["serve", "--addr", "0.0.0.0:0", "--db", db.to_str().unwrap()])
        .env_remove("KINCAL_TOKEN")
        .env_remove("KINCAL_INSECURE_OPEN")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("refusing to listen on 0.0.0.0:0 with no account and no token")
            && err.contains("kincal users add")
            && err.contains("--token")
            && err.contains("--insecure-open"),
        "{err}"
    );
    assert!(!db.exists(), "nothing is created when serve refuses");
    // With a token, or --insecure-open, it starts (and says where it listens).
    for extra in [
        &["--token", "s3cret-token-for-the-test"][..],
        &["--insecure-open"][..],
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_kincal"))
            .args(["serve", "--addr", "0.0.0.0:0", "--db", db.to_str().unwrap()])
            .args(extra)
            .env_remove("KINCAL_TOKEN")
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let mut line = String::new();
        std::io::BufRead::read_line(
            &mut std::io::BufReader::new(child.stdout.take().unwrap()),
            &mut line,
        )
        .unwrap();
        child.kill().unwrap();
        child.wait().unwrap();
        assert!(
            line.starts_with("listening on http://0.0.0.0:"),
            "{extra:?}: {line}"
        );
    }
}

#[test]
fn calibrate_takes_5000_points_with_distances() {
    // 12.5 million pair distances a pass: once refused as a pass too long to stop, now a
    // stop (Ctrl-C, --max-job-secs) is seen inside a pass and the CLI does the work.
    let dir = tempfile::tempdir().unwrap();
    let data = simulate(dir.path(), "HP20D", "3d", "5000");
    let v = ok_json(&[
        "calibrate",
        "--robot",
        "HP20D",
        "--data",
        &data,
        "--model",
        "dh-",
        "--objective",
        "distances",
        "--json",
    ]);
    assert_eq!(v["objective"], "distances");
    assert_eq!(v["points"], 5000);
    assert!(
        v["rms_after_mm"].as_f64().unwrap() < 0.2 * v["rms_before_mm"].as_f64().unwrap(),
        "{v}"
    );
}
