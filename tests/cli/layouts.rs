//! Layout refusals and the per-test validation summary on the command line.

use super::{kincal, ok_json, simulate};
use std::path::Path;

/// Runs a refused command: exit code 2, nothing on stdout; returns stderr.
fn exit_2(args: &[&str]) -> String {
    let out = kincal(args);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.stdout.is_empty());
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_owned()
}

fn joints(n: usize) -> String {
    (0..n)
        .map(|i| format!("{} 20 -30 {} 40 {}\n", i * 7, i, -(i as i64)))
        .collect()
}

fn positions(n: usize) -> String {
    (0..n).map(|i| format!("{} 200 300\n", 1000 + i)).collect()
}

#[test]
fn inconsistent_layouts_exit_2_naming_file_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = ["calibrate", "--robot", "HP20D", "--model", "dh-"];
    // Different row counts: the first row without a partner.
    let (j, p) = (
        write(d, "j.txt", &joints(30)),
        write(d, "p.txt", &positions(29)),
    );
    let msg = exit_2(&[&base[..], &["--joints", &j, "--positions", &p]].concat());
    assert!(
        msg.contains(&format!("{j}: line 30: this row has no partner")),
        "{msg}"
    );
    // A missing column in a file without a header.
    let f = write(d, "nohead.csv", &joints(30).replace(' ', ","));
    let msg = exit_2(
        &[
            &base[..],
            &["--data", &f, "--columns", "q1,q2,q3,q4,q5,q6,x,y"],
        ]
        .concat(),
    );
    assert!(msg.contains("missing column z"), "{msg}");
    // A column missing from one row.
    let mut rows = positions(30);
    rows = rows.replacen("1004 200 300", "1004 200", 1);
    let p = write(d, "p5.txt", &rows);
    let j = write(d, "j30.txt", &joints(30));
    let msg = exit_2(&[&base[..], &["--joints", &j, "--positions", &p]].concat());
    assert!(
        msg.contains(&format!("{p}: line 5: the row has 2 fields but 3")),
        "{msg}"
    );
    // Mixed delimiters in one file.
    let p = write(
        d,
        "pm.txt",
        &positions(30).replacen("1007 200 300", "1007,200,300", 1),
    );
    let msg = exit_2(&[&base[..], &["--joints", &j, "--positions", &p]].concat());
    assert!(
        msg.contains(&format!("{p}: line 8, column 1: mixed delimiters")),
        "{msg}"
    );
    let f = write(
        d,
        "mixed.csv",
        "q1,q2,q3,q4,q5,q6,x,y,z\n1,2,3,4,5,6,100,200,300\n1;2;3;4;5;6;100;200;300\n",
    );
    let msg = exit_2(&[&base[..], &["--data", &f]].concat());
    assert!(msg.contains("line 3, column 1: mixed delimiters"), "{msg}");
    // Unknown units and delimiters are named.
    let msg = exit_2(&[&base[..], &["--data", &f, "--angle-unit", "grad"]].concat());
    assert!(msg.contains("'grad'"), "{msg}");
    let msg = exit_2(&[&base[..], &["--data", &f, "--delimiter", "pipe"]].concat());
    assert!(msg.contains("'pipe'"), "{msg}");
}

#[test]
fn calibrate_validate_prints_the_summary_with_one_row_per_test() {
    let dir = tempfile::tempdir().unwrap();
    let cal = simulate(dir.path(), "MH5-Hi", "3d", "71");
    let val = dir.path().join("validation.csv");
    let text = std::fs::read_to_string(&val).unwrap();
    let mut lines = text.lines();
    let mut tagged = format!("{},test\n", lines.next().unwrap());
    for (i, l) in lines.enumerate() {
        tagged += &format!("{l},{}\n", if i < 10 { "step" } else { "cube" });
    }
    let val = write(dir.path(), "tagged.csv", &tagged);
    let args = [
        "calibrate",
        "--robot",
        "MH5-Hi",
        "--data",
        &cal,
        "--model",
        "dh-",
        "--validate",
        &val,
    ];
    let out = kincal(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("validation on 30 held-out points"), "{text}");
    assert!(text.lines().any(|l| l.starts_with("RMS mm")), "{text}");
    assert!(text.lines().any(|l| l.starts_with("step ")), "{text}");
    assert!(text.lines().any(|l| l.starts_with("cube ")), "{text}");
    // The JSON's per-test statistics are those of the tests' own rows.
    let v = ok_json(&[&args[..], &["--json"]].concat());
    let v = &v["validation"];
    let errors: Vec<f64> = v["calibrated"]["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e.as_f64().unwrap())
        .collect();
    let t = v["per_test"].as_array().unwrap();
    assert_eq!(t.len(), 2);
    assert_eq!(
        (t[0]["test"].as_str(), t[0]["points"].as_u64()),
        (Some("step"), Some(10))
    );
    let mean = errors[..10].iter().sum::<f64>() / 10.0;
    let max = errors[10..].iter().cloned().fold(0.0, f64::max);
    assert!((t[0]["calibrated"]["mean"].as_f64().unwrap() - mean).abs() < 1e-12);
    assert!((t[1]["calibrated"]["max"].as_f64().unwrap() - max).abs() < 1e-12);
}

#[test]
fn correct_reads_targets_in_metres_and_radians() {
    let dir = tempfile::tempdir().unwrap();
    let cal = simulate(dir.path(), "MH5-Hi", "3d", "71");
    let r = ok_json(&[
        "calibrate",
        "--robot",
        "MH5-Hi",
        "--data",
        &cal,
        "--model",
        "dh-",
        "--json",
    ]);
    let result = write(dir.path(), "r.json", &r.to_string());
    let mm = write(
        dir.path(),
        "mm.csv",
        "q1,q2,q3,q4,q5,q6\n10,20,-10,5,30,0\n",
    );
    let rad = format!(
        "q1,q2,q3,q4,q5,q6\n{}\n",
        [10.0f64, 20.0, -10.0, 5.0, 30.0, 0.0]
            .map(|v| v.to_radians().to_string())
            .join(",")
    );
    let rad = write(dir.path(), "rad.csv", &rad);
    let base = [
        "correct",
        "--robot",
        "MH5-Hi",
        "--result",
        &result,
        "--targets",
    ];
    let a = ok_json(&[&base[..], &[&mm]].concat());
    let b = ok_json(&[&base[..], &[&rad, "--angle-unit", "rad"]].concat());
    let q = |v: &serde_json::Value| -> Vec<f64> {
        v["corrections"][0]["q_deg"]
            .as_array()
            .map(|q| q.iter().map(|x| x.as_f64().unwrap()).collect())
            .unwrap_or_default()
    };
    let (na, nb) = (q(&a), q(&b));
    assert_eq!(na.len(), 6, "{a}");
    assert!(
        (na[1] - 20.0).abs() > 1e-3,
        "the calibrated robot needs a correction: {na:?}"
    );
    for (x, y) in na.iter().zip(&nb) {
        assert!((x - y).abs() < 1e-9, "{x} vs {y}");
    }
}
