//! `kincal calibrate --drop-outliers` as a script calls it: the Meca500 set with three readings
//! of distinct poses moved by 2 mm; the text output names their lines, `--json` drops them.

#[macro_use]
#[path = "support/shared_data.rs"]
mod shared_data;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn real(path: &str) -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/real")).join(path)
}

fn kincal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(args)
        .output()
        .unwrap()
}

/// The Meca500 calibration file with the z of data rows `rows` (file line = row + 2) raised 2 mm.
fn corrupted(dir: &Path, rows: &[usize]) -> String {
    let text = std::fs::read_to_string(real("meca500-faro-2023-06/data.csv")).unwrap();
    let out: Vec<String> = text
        .lines()
        .enumerate()
        .map(|(i, line)| {
            if i == 0 || !rows.contains(&(i - 1)) {
                return line.to_string();
            }
            let mut f: Vec<String> = line.split(',').map(str::to_string).collect();
            let z: f64 = f[8].trim().parse().unwrap();
            f[8] = format!("{}", z + 2.0);
            f.join(",")
        })
        .collect();
    let path = dir.join("bad.csv");
    std::fs::write(&path, out.join("\n") + "\n").unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn calibrate_prints_the_outliers_and_drop_outliers_refits_without_them() {
    need_shared_data!();
    let dir = tempfile::tempdir().unwrap();
    // Rows 10, 200, 400: one reading each of three different poses (three readings a pose).
    let data = corrupted(dir.path(), &[10, 200, 400]);
    let robot = real("meca500-faro-2023-06/robot.json");
    let validate = real("meca500-faro-2023-06/validate.csv");
    let base = [
        "calibrate",
        "--robot-file",
        robot.to_str().unwrap(),
        "--data",
        &data,
        "--model",
        "dh-",
        "--calibrate-tool",
    ];
    let out = kincal(&base);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("outliers: 3 suspected rows"), "{text}");
    for line in [12, 202, 402] {
        assert!(
            text.contains(&format!("line {line:>6}  residual")),
            "{text}"
        );
    }
    assert!(
        text.contains("--drop-outliers refits without them"),
        "{text}"
    );

    let mut args = base.to_vec();
    args.extend(["--drop-outliers", "--validate", validate.to_str().unwrap()]);
    let out = kincal(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("dropped lines [12,202,402]: residual RMS"),
        "{text}"
    );
    assert!(
        text.contains("on 564 points ->") && text.contains("on 561"),
        "{text}"
    );
    assert!(text.contains("validation RMS"), "{text}");
    assert!(
        text.contains("first fit") && text.contains("in SE"),
        "{text}"
    );

    args.push("--json");
    let out = kincal(&args);
    let doc: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(doc["dropped_lines"], serde_json::json!([12, 202, 402]));
    assert_eq!(doc["points"], 561);
    assert!(
        doc["outlier_screen"]["first_fit"]["rms_after_mm"]
            .as_f64()
            .unwrap()
            > doc["rms_after_mm"].as_f64().unwrap()
    );
}

#[test]
fn drop_outliers_is_refused_for_stage_1() {
    need_shared_data!();
    let out = kincal(&[
        "calibrate",
        "--robot-file",
        real("meca500-faro-2023-06/robot.json").to_str().unwrap(),
        "--data",
        real("meca500-faro-2023-06/data.csv").to_str().unwrap(),
        "--model",
        "dh-",
        "--stage",
        "assess",
        "--drop-outliers",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("drop_outliers needs a Stage 2"), "{err}");
}
