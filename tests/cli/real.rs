//! The raw files of the two real laser-tracker sets (`../shared/data/real/*/raw/`), read with
//! the flags the README shows, against the converted CSVs beside them.

use super::{kincal, ok_json};
use kincal::dataset::{
    Dataset, LengthUnit, ParseOptions, parse, parse_columns, parse_csv, parse_paired,
};
use serde_json::Value;
use std::path::{Path, PathBuf};

const REAL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/real");
const MECA_COLUMNS: &str = "q1,q2,q3,q4,q5,q6,x,y,z,-,-,-";

fn real(rel: &str) -> PathBuf {
    let p = Path::new(REAL).join(rel);
    assert!(
        p.exists(),
        "{} is missing: these tests need the real data sets in ../shared/data/real (see its README)",
        p.display()
    );
    p
}

fn read(rel: &str) -> Vec<u8> {
    std::fs::read(real(rel)).unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn meca_raw(name: &str) -> String {
    format!("meca500-faro-2023-06/raw/data_calibration__{name}_Output.csv")
}

fn meca_options() -> ParseOptions {
    ParseOptions {
        length_unit: LengthUnit::M,
        columns: Some(parse_columns(MECA_COLUMNS).unwrap()),
        ..ParseOptions::default()
    }
}

/// Asserts row `i` of `a` and row `j` of `b` agree: positions within `tol_mm`, joints within
/// `tol_deg` (the converted CSVs keep 10 significant digits of the raw joint values: up to
/// 5e-8 deg at 100 deg).
fn assert_same_row(a: &Dataset, i: usize, b: &Dataset, j: usize, tol_mm: f64, tol_deg: f64) {
    for k in 0..3 {
        let (x, y) = (a.values[3 * i + k], b.values[3 * j + k]);
        assert!((x - y).abs() <= tol_mm, "row {i}/{j} value {k}: {x} vs {y}");
    }
    for (x, y) in a.q_row(i).iter().zip(b.q_row(j)) {
        assert!((x - y).abs() <= tol_deg, "row {i}/{j} joints: {x} vs {y}");
    }
}

#[test]
fn meca500_raw_files_in_metres_without_a_header_give_the_points_of_the_converted_csvs() {
    need_shared_data!();
    for (files, csv) in [
        (
            ["CAL00004_Right_Large160", "CAL00005_Left_Large160"],
            "data.csv",
        ),
        (
            ["CAL00004_Right_Small80", "CAL00005_Left_Small80"],
            "validate.csv",
        ),
    ] {
        let conv = parse_csv(&read(&format!("meca500-faro-2023-06/{csv}")), usize::MAX).unwrap();
        let mut row = 0;
        for f in files {
            let raw = parse(&read(&meca_raw(f)), &meca_options(), usize::MAX).unwrap();
            assert_eq!(raw.lines[0], 1, "no header line");
            // Every pose was read three times in a row: one pose per three rows.
            let ids = raw.pose_ids();
            assert_eq!(ids.len(), 3 * (ids.iter().max().unwrap() + 1), "{f}");
            assert!(ids.chunks(3).all(|c| c[0] == c[1] && c[1] == c[2]), "{f}");
            for i in 0..raw.points() {
                assert_same_row(&raw, i, &conv, row, 1e-9, 1e-7);
                row += 1;
            }
        }
        assert_eq!(
            row,
            conv.points(),
            "{csv} is the concatenation of {files:?}"
        );
    }
}

/// Two raw files one after the other, as one file.
fn concat(dir: &Path, name: &str, parts: &[String]) -> PathBuf {
    let bytes: Vec<u8> = parts.iter().flat_map(|p| read(p)).collect();
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// Asserts two Stage 2 results agree: estimates, residual RMS and validation statistics.
fn assert_same_calibration(a: &Value, b: &Value, tol: f64) {
    let (pa, pb) = (
        a["parameters"].as_array().unwrap(),
        b["parameters"].as_array().unwrap(),
    );
    assert_eq!(pa.len(), pb.len());
    assert!(!pa.is_empty());
    for (x, y) in pa.iter().zip(pb) {
        assert_eq!(x["name"], y["name"]);
        let (ex, ey) = (
            x["estimate"].as_f64().unwrap(),
            y["estimate"].as_f64().unwrap(),
        );
        assert!((ex - ey).abs() < tol, "{}: {ex} vs {ey}", x["name"]);
    }
    let f = |v: &Value, p: &[&str]| p.iter().fold(v, |v, k| &v[*k]).as_f64().unwrap();
    for path in [
        &["rms_after_mm"][..],
        &["validation", "calibrated", "rms"],
        &["validation", "nominal", "stats", "mean"],
    ] {
        let (x, y) = (f(a, path), f(b, path));
        assert!((x - y).abs() < tol, "{path:?}: {x} vs {y}");
    }
    assert_eq!(a["points"], b["points"]);
}

#[test]
fn meca500_calibration_on_the_raw_files_equals_the_one_on_the_converted_csvs() {
    need_shared_data!();
    let dir = tempfile::tempdir().unwrap();
    let data = concat(
        dir.path(),
        "large160.csv",
        &[
            meca_raw("CAL00004_Right_Large160"),
            meca_raw("CAL00005_Left_Large160"),
        ],
    );
    let val = concat(
        dir.path(),
        "small80.csv",
        &[
            meca_raw("CAL00004_Right_Small80"),
            meca_raw("CAL00005_Left_Small80"),
        ],
    );
    let robot = real("meca500-faro-2023-06/robot.json");
    let base = [
        "calibrate",
        "--robot-file",
        s(&robot),
        "--model",
        "dh-",
        "--json",
    ];
    let raw = ok_json(
        &[
            &base[..],
            &["--data", s(&data), "--validate", s(&val)],
            &["--length-unit", "m", "--columns", MECA_COLUMNS],
        ]
        .concat(),
    );
    let conv_data = real("meca500-faro-2023-06/data.csv");
    let conv_val = real("meca500-faro-2023-06/validate_pose.csv");
    let conv = ok_json(
        &[
            &base[..],
            &["--data", s(&conv_data), "--validate", s(&conv_val)],
        ]
        .concat(),
    );
    assert_eq!(raw["points"], 564);
    assert_same_calibration(&raw, &conv, 1e-5);
    // ISO 9283 from the repeated readings alone equals the one from the pose column.
    let (ri, ci) = (
        &raw["validation"]["iso9283"],
        &conv["validation"]["iso9283"],
    );
    assert_eq!(ri["calibrated"]["poses"].as_array().unwrap().len(), 190);
    assert_eq!(ci["calibrated"]["poses"].as_array().unwrap().len(), 190);
    for m in ["nominal", "calibrated"] {
        let (x, y) = (
            ri[m]["ap_mean"].as_f64().unwrap(),
            ci[m]["ap_mean"].as_f64().unwrap(),
        );
        assert!((x - y).abs() < 1e-5, "{m} AP mean {x} vs {y}");
        let (x, y) = (
            ri[m]["rp_max"].as_f64().unwrap(),
            ci[m]["rp_max"].as_f64().unwrap(),
        );
        assert!((x - y).abs() < 1e-6 && x > 0.0, "{m} RP max {x} vs {y}");
    }
    assert!(
        raw["validation"]["iso9283_poses_from"]
            .as_str()
            .unwrap()
            .contains("repeated")
    );
}

const IRB_JOINTS: &str = "abb-irb120-faro/raw/4-DataProcess__Input__measured_joints.txt";
const IRB_BAD_POSES: [usize; 18] = [
    21, 50, 115, 133, 134, 135, 143, 178, 251, 257, 336, 388, 399, 708, 720, 849, 916, 976,
];

fn irb_smr(k: usize) -> String {
    format!("abb-irb120-faro/raw/4-DataProcess__Input__measured_SMR_{k}.txt")
}

/// The raw row of each converted row (the converted rows keep the raw order).
fn matching_rows(raw: &Dataset, conv: &Dataset) -> Vec<usize> {
    let mut out = Vec::new();
    let mut r = 0;
    for i in 0..conv.points() {
        let near = |r: usize| {
            raw.q_row(r)
                .iter()
                .zip(conv.q_row(i))
                .all(|(a, b)| (a - b).abs() < 1e-6)
        };
        while r < raw.points() && !near(r) {
            r += 1;
        }
        assert!(r < raw.points(), "converted row {i} has no raw row");
        out.push(r);
        r += 1;
    }
    out
}

#[test]
fn irb120_raw_joints_and_reflector_files_paired_give_the_points_of_the_converted_csvs() {
    need_shared_data!();
    let joints = read(IRB_JOINTS);
    for k in 1..=3 {
        let smr = irb_smr(k);
        let raw = parse_paired(
            (IRB_JOINTS, &joints),
            (&smr, &read(&smr)),
            &ParseOptions::default(),
            usize::MAX,
        )
        .unwrap();
        assert_eq!(raw.points(), 1000);
        let mut conv = parse_csv(
            &read(&format!("abb-irb120-faro/smr{k}_data.csv")),
            usize::MAX,
        )
        .unwrap();
        let val = parse_csv(
            &read(&format!("abb-irb120-faro/smr{k}_validate.csv")),
            usize::MAX,
        )
        .unwrap();
        assert_eq!((conv.points(), val.points()), (200, 782));
        conv.q_deg.extend(&val.q_deg);
        conv.values.extend(&val.values);
        let rows = matching_rows(&raw, &conv);
        let dropped: Vec<usize> = (0..1000).filter(|i| !rows.contains(i)).collect();
        assert_eq!(dropped, IRB_BAD_POSES, "the README's 18 bad poses");
        for (i, &r) in rows.iter().enumerate() {
            // 10 significant digits in the converted CSVs: 5e-10 relative.
            assert_same_row(&raw, r, &conv, i, 3e-6, 1e-7);
        }
    }
}

/// The given lines (0-based rows) of a raw file, verbatim.
fn lines_of(rel: &str, rows: &[usize]) -> String {
    let text = String::from_utf8(read(rel)).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    rows.iter().map(|&r| format!("{}\n", lines[r])).collect()
}

#[test]
fn irb120_calibration_on_the_paired_raw_files_equals_the_one_on_the_converted_csvs() {
    need_shared_data!();
    let dir = tempfile::tempdir().unwrap();
    let joints = read(IRB_JOINTS);
    let raw = parse_paired(
        (IRB_JOINTS, &joints),
        ("smr1", &read(&irb_smr(1))),
        &ParseOptions::default(),
        usize::MAX,
    )
    .unwrap();
    let write = |name: &str, rel: &str, csv: &str| {
        let conv = parse_csv(&read(csv), usize::MAX).unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, lines_of(rel, &matching_rows(&raw, &conv))).unwrap();
        path
    };
    let dj = write(
        "data_joints.txt",
        IRB_JOINTS,
        "abb-irb120-faro/smr1_data.csv",
    );
    let dp = write(
        "data_smr1.txt",
        &irb_smr(1),
        "abb-irb120-faro/smr1_data.csv",
    );
    let vj = write(
        "val_joints.txt",
        IRB_JOINTS,
        "abb-irb120-faro/smr1_validate.csv",
    );
    let vp = write(
        "val_smr1.txt",
        &irb_smr(1),
        "abb-irb120-faro/smr1_validate.csv",
    );
    let robot = real("abb-irb120-faro/robot_smr1.json");
    let base = [
        "calibrate",
        "--robot-file",
        s(&robot),
        "--model",
        "dh-",
        "--json",
    ];
    let from_raw = ok_json(
        &[
            &base[..],
            &["--joints", s(&dj), "--positions", s(&dp)],
            &["--validate-joints", s(&vj), "--validate-positions", s(&vp)],
        ]
        .concat(),
    );
    let (cd, cv) = (
        real("abb-irb120-faro/smr1_data.csv"),
        real("abb-irb120-faro/smr1_validate.csv"),
    );
    let conv = ok_json(&[&base[..], &["--data", s(&cd), "--validate", s(&cv)]].concat());
    assert_eq!(from_raw["points"], 200);
    assert_same_calibration(&from_raw, &conv, 1e-4);
}

#[test]
fn simulated_files_in_metres_and_radians_calibrate_as_the_ones_in_mm_and_degrees() {
    let dir = tempfile::tempdir().unwrap();
    let run = |sub: &str, units: &[&str]| -> (Value, String) {
        let out = dir.path().join(sub);
        let sim = [
            &[
                "simulate", "--robot", "HP20D", "--kind", "3d", "--points", "60",
            ][..],
            &["--seed", "3", "--out", s(&out)],
            units,
        ]
        .concat();
        assert!(kincal(&sim).status.success());
        let (cal, val) = (out.join("calibration.csv"), out.join("validation.csv"));
        let args = [
            &[
                "calibrate",
                "--robot",
                "HP20D",
                "--model",
                "dh-",
                "--calibrate-tool",
                "--json",
            ][..],
            &["--data", s(&cal), "--validate", s(&val)],
            units,
        ]
        .concat();
        (ok_json(&args), std::fs::read_to_string(&cal).unwrap())
    };
    let (mm, mm_file) = run("mm", &[]);
    let (m, m_file) = run("m", &["--length-unit", "m", "--angle-unit", "rad"]);
    // The files really are in other units: the second row's first joint and x.
    let cell = |f: &str, c: usize| -> f64 {
        f.lines()
            .nth(1)
            .unwrap()
            .split(',')
            .nth(c)
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!((cell(&m_file, 0).to_degrees() - cell(&mm_file, 0)).abs() < 1e-9);
    assert!((cell(&m_file, 6) * 1000.0 - cell(&mm_file, 6)).abs() < 1e-9);
    assert!(cell(&mm_file, 6).abs() > 10.0);
    assert_same_calibration(&m, &mm, 1e-9);
}

#[test]
fn a_validation_file_in_other_units_than_the_data_has_its_own_flags() {
    need_shared_data!();
    let data = real(&meca_raw("CAL00004_Right_Large160"));
    let val = real("meca500-faro-2023-06/validate_pose.csv");
    let robot = real("meca500-faro-2023-06/robot.json");
    let args = [
        "calibrate",
        "--robot-file",
        s(&robot),
        "--model",
        "dh-",
        "--data",
        s(&data),
        "--length-unit",
        "m",
        "--columns",
        MECA_COLUMNS,
        "--validate",
        s(&val),
        "--validate-columns",
        "header",
    ];
    let out = kincal(&args);
    assert_eq!(out.status.code(), Some(2));
    let msg = String::from_utf8_lossy(&out.stderr);
    assert!(
        msg.contains("validate_pose.csv") && msg.contains("millimetres"),
        "{msg}"
    );
    let more = ["--validate-length-unit", "mm", "--json"];
    let v = ok_json(&[&args[..], &more].concat());
    let rms = v["validation"]["calibrated"]["rms"].as_f64().unwrap();
    assert!(rms < 0.2, "{rms}");
}
