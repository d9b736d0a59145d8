//! The outlier screen on real tracker data (`../shared/data/real`): five single readings of
//! the Meca500 set, each of a different pose, moved by 1 to 3 mm in random directions, must be
//! exactly the rows the screen suspects; `drop_outliers` drops them and the refit's estimates
//! come back to within their standard errors of the fit of the clean file. The clean files of
//! both sets must flag nothing.

#[macro_use]
#[path = "support/shared_data.rs"]
mod shared_data;

use kincal::calib::robots::{Robot, RobotSpec};
use kincal::calib::solve::Control;
use kincal::dataset::{Dataset, parse_csv};
use kincal::job::execute::execute;
use kincal::job::prepare::prepare;
use kincal::job::spec::JobSpec;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::{Value, json};
use std::path::PathBuf;

fn real(path: &str) -> PathBuf {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/real")).join(path);
    assert!(
        p.exists(),
        "{} is missing: these tests need the shared real data sets",
        p.display()
    );
    p
}

fn robot(path: &str) -> Robot {
    let spec: RobotSpec = serde_json::from_slice(&std::fs::read(real(path)).unwrap()).unwrap();
    spec.to_robot().unwrap()
}

fn run(robot: &Robot, cal: &Dataset, val: Option<&Dataset>, request: Value) -> Value {
    let spec: JobSpec = serde_json::from_value(request).unwrap();
    let mut job = prepare(&spec, robot.clone(), cal).unwrap();
    if let Some(v) = val {
        job = job.with_validation(v.clone()).unwrap();
    }
    serde_json::to_value(execute(&job, Control::default()).unwrap()).unwrap()
}

fn lines(doc: &Value, key: &str) -> Vec<u64> {
    if key == "outliers" {
        doc[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|o| o["line"].as_u64().unwrap())
            .collect()
    } else {
        doc[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| l.as_u64().unwrap())
            .collect()
    }
}

/// Largest clean residual in robust sigmas from the median.
fn worst_sigmas(doc: &Value) -> f64 {
    let s = &doc["outlier_screen"];
    let (m, sc) = (
        s["median_mm"].as_f64().unwrap(),
        s["scale_mm"].as_f64().unwrap(),
    );
    s["residuals_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| (r.as_f64().unwrap() - m).abs() / sc)
        .fold(0.0, f64::max)
}

/// The file with rows `rows` (0-based data rows) moved by `mm[k]` in random directions.
fn corrupt(text: &str, rows: &[usize], mm: &[f64], rng: &mut StdRng) -> String {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let Some(k) = (i > 0)
            .then(|| rows.iter().position(|&r| r + 1 == i))
            .flatten()
        else {
            out.push(line.to_string());
            continue;
        };
        let mut f: Vec<f64> = line.split(',').map(|v| v.trim().parse().unwrap()).collect();
        let d: [f64; 3] = loop {
            let v: [f64; 3] = [
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
                rng.gen_range(-1.0..1.0),
            ];
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if n > 0.1 && n <= 1.0 {
                break v.map(|c| c / n);
            }
        };
        let n = f.len();
        for c in 0..3 {
            f[n - 3 + c] += mm[k] * d[c];
        }
        out.push(
            f.iter()
                .map(|v| format!("{v}"))
                .collect::<Vec<_>>()
                .join(","),
        );
    }
    out.join("\n") + "\n"
}

#[test]
fn five_corrupted_meca500_readings_are_found_dropped_and_the_refit_returns_to_the_clean_fit() {
    need_shared_data!();
    let dir = "meca500-faro-2023-06";
    let robot = robot(&format!("{dir}/robot.json"));
    let text = std::fs::read_to_string(real(&format!("{dir}/data.csv"))).unwrap();
    let clean = parse_csv(text.as_bytes(), usize::MAX).unwrap();
    let val = parse_csv(
        &std::fs::read(real(&format!("{dir}/validate.csv"))).unwrap(),
        usize::MAX,
    )
    .unwrap();
    // One reading of each of five distinct poses (a beam break hits one reading, not three).
    let mut rng = StdRng::seed_from_u64(11);
    let pose = clean.measurements().pose;
    let mut rows: Vec<usize> = Vec::new();
    while rows.len() < 5 {
        let r = rng.gen_range(0..clean.points());
        if rows.iter().all(|&o| pose[o] != pose[r]) {
            rows.push(r);
        }
    }
    rows.sort_unstable();
    let mm: Vec<f64> = (0..5).map(|_| rng.gen_range(1.0..3.0)).collect();
    let bad = parse_csv(corrupt(&text, &rows, &mm, &mut rng).as_bytes(), usize::MAX).unwrap();
    let expected: Vec<u64> = rows.iter().map(|&r| r as u64 + 2).collect();
    assert_eq!(
        rows.iter().map(|&r| bad.lines[r]).collect::<Vec<_>>(),
        expected
    );

    for model in [
        json!({"model": "dh-", "calibrate_tool": true}),
        json!({"model": "auto"}),
    ] {
        let with = |extra: Value| {
            let mut r = model.clone();
            r.as_object_mut()
                .unwrap()
                .extend(extra.as_object().unwrap().clone());
            r
        };
        let screened = run(&robot, &bad, Some(&val), model.clone());
        let refit = run(
            &robot,
            &bad,
            Some(&val),
            with(json!({"drop_outliers": true})),
        );
        // Auto's choice on the corrupted file, fitted to the clean one (same bounds, objective).
        let reference = if model["model"] == "auto" {
            let a = &refit["auto"];
            let widened: serde_json::Map<String, Value> = a["widened_bounds"]
                .as_array()
                .unwrap()
                .iter()
                .map(|w| (w["name"].as_str().unwrap().to_string(), w["to"].clone()))
                .collect();
            run(
                &robot,
                &clean,
                Some(&val),
                json!({"params": a["parameters"], "objective": "positions", "bound_overrides": widened}),
            )
        } else {
            run(&robot, &clean, Some(&val), model.clone())
        };
        assert_eq!(
            lines(&screened, "outliers"),
            expected,
            "{model}: {}",
            screened["outliers"]
        );
        assert_eq!(lines(&screened, "dropped_lines"), Vec::<u64>::new());
        assert_eq!(lines(&refit, "dropped_lines"), expected, "{model}");
        assert_eq!(refit["points"], clean.points() - 5);
        if model["model"] == "auto" {
            assert_eq!(refit["auto"]["chosen"], screened["auto"]["chosen"]);
        }
        let first = &refit["outlier_screen"]["first_fit"];
        assert_eq!(first["parameters"], screened["parameters"]);
        // The refit against the clean fit, parameter by parameter, in the clean fit's sigmas.
        let (mut worst_refit, mut worst_bad) = (0.0f64, 0.0f64);
        for p in reference["parameters"].as_array().unwrap() {
            let find = |d: &Value| -> f64 {
                d["parameters"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|q| q["name"] == p["name"])
                    .unwrap()["estimate"]
                    .as_f64()
                    .unwrap()
            };
            let se = p["std_error"].as_f64().unwrap();
            let e = p["estimate"].as_f64().unwrap();
            let (r, b) = ((find(&refit) - e) / se, (find(&screened) - e) / se);
            assert!(
                r.abs() < 1.0,
                "{model}: {} moved {r:.2} standard errors from the clean fit",
                p["name"]
            );
            worst_refit = worst_refit.max(r.abs());
            worst_bad = worst_bad.max(b.abs());
        }
        let s = &screened["outlier_screen"];
        let flagged: Vec<String> = screened["outliers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|o| {
                format!(
                    "{}: {:.3} mm",
                    o["line"],
                    o["residual_mm"].as_f64().unwrap()
                )
            })
            .collect();
        let vrms = |d: &Value| d["validation"]["calibrated"]["rms"].as_f64().unwrap();
        eprintln!(
            "Meca500 {model}, rows moved by {}: threshold {:.4} mm (median {:.4} + 6 x {:.4}); flagged {}; smallest flagged {:.1} robust sigmas, largest clean {:.2}",
            mm.iter()
                .map(|v| format!("{v:.2}"))
                .collect::<Vec<_>>()
                .join(", "),
            s["threshold_mm"].as_f64().unwrap(),
            s["median_mm"].as_f64().unwrap(),
            s["scale_mm"].as_f64().unwrap(),
            flagged.join(", "),
            smallest_flagged_sigmas(&screened),
            worst_clean_sigmas(&screened),
        );
        eprintln!(
            "  residual RMS clean {:.4} mm, corrupted {:.4}, refit {:.4}; validation RMS clean {:.4}, corrupted {:.4}, refit {:.4}; largest estimate shift from the clean fit: corrupted {worst_bad:.2} SE, refit {worst_refit:.2} SE",
            reference["rms_after_mm"].as_f64().unwrap(),
            screened["rms_after_mm"].as_f64().unwrap(),
            refit["rms_after_mm"].as_f64().unwrap(),
            vrms(&reference),
            vrms(&screened),
            vrms(&refit),
        );
        assert_eq!(
            first["validation_rms_mm"].as_f64().unwrap(),
            vrms(&screened)
        );
    }
}

fn sigmas(doc: &Value) -> Vec<(f64, bool)> {
    let s = &doc["outlier_screen"];
    let (m, sc) = (
        s["median_mm"].as_f64().unwrap(),
        s["scale_mm"].as_f64().unwrap(),
    );
    let flagged: Vec<u64> = doc["outliers"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["row"].as_u64().unwrap())
        .collect();
    s["residuals_mm"]
        .as_array()
        .unwrap()
        .iter()
        .enumerate()
        .map(|(i, r)| {
            (
                (r.as_f64().unwrap() - m).abs() / sc,
                flagged.contains(&(i as u64)),
            )
        })
        .collect()
}

fn smallest_flagged_sigmas(doc: &Value) -> f64 {
    sigmas(doc)
        .iter()
        .filter(|s| s.1)
        .map(|s| s.0)
        .fold(f64::INFINITY, f64::min)
}

fn worst_clean_sigmas(doc: &Value) -> f64 {
    sigmas(doc)
        .iter()
        .filter(|s| !s.1)
        .map(|s| s.0)
        .fold(0.0, f64::max)
}

#[test]
fn clean_meca500_flags_no_row_and_the_irb120_flags_only_poses_every_reflector_misses() {
    need_shared_data!();
    let mut irb: Vec<Vec<u64>> = Vec::new();
    let mut irb_worst: Vec<u64> = Vec::new();
    for (dir, robot_file, cal, request) in [
        (
            "meca500-faro-2023-06",
            "robot.json",
            "data.csv",
            json!({"model": "dh-", "calibrate_tool": true}),
        ),
        (
            "meca500-faro-2023-06",
            "robot.json",
            "data.csv",
            json!({"model": "auto"}),
        ),
        (
            "abb-irb120-faro",
            "robot_smr1.json",
            "smr1_data.csv",
            json!({"model": "auto"}),
        ),
        (
            "abb-irb120-faro",
            "robot_smr2.json",
            "smr2_data.csv",
            json!({"model": "auto"}),
        ),
        (
            "abb-irb120-faro",
            "robot_smr3.json",
            "smr3_data.csv",
            json!({"model": "auto"}),
        ),
    ] {
        let robot = robot(&format!("{dir}/{robot_file}"));
        let data = parse_csv(
            &std::fs::read(real(&format!("{dir}/{cal}"))).unwrap(),
            usize::MAX,
        )
        .unwrap();
        let doc = run(&robot, &data, None, request.clone());
        let s = &doc["outlier_screen"];
        eprintln!(
            "{dir}/{cal} {request}: median {:.4} mm, robust sigma {:.4} mm, threshold {:.4} mm, largest row {:.2} robust sigmas, flagged {:?}",
            s["median_mm"].as_f64().unwrap(),
            s["scale_mm"].as_f64().unwrap(),
            s["threshold_mm"].as_f64().unwrap(),
            worst_sigmas(&doc),
            doc["outliers"]
                .as_array()
                .unwrap()
                .iter()
                .map(|o| format!(
                    "{}: {:.2} mm",
                    o["line"],
                    o["residual_mm"].as_f64().unwrap()
                ))
                .collect::<Vec<_>>()
        );
        if dir.starts_with("meca") {
            assert_eq!(
                doc["outliers"],
                json!([]),
                "{dir}/{cal}: clean rows flagged"
            );
        } else {
            irb.push(lines(&doc, "outliers"));
            let r = doc["outlier_screen"]["residuals_mm"].as_array().unwrap();
            let i = (0..r.len())
                .max_by(|&a, &b| r[a].as_f64().unwrap().total_cmp(&r[b].as_f64().unwrap()))
                .unwrap();
            irb_worst.push(data.lines[i]);
        }
    }
    // The IRB120's three reflectors are read at the same poses: the worst row of each file is
    // one pose, flagged in every file, and the screen flags few rows at all (at most 2%).
    for f in &irb {
        assert!(f.len() <= 4, "{irb:?}");
    }
    let worst: Vec<u64> = irb_worst.clone();
    assert!(worst.iter().all(|w| *w == worst[0]), "worst rows {worst:?}");
    assert!(irb.iter().all(|f| f.contains(&worst[0])), "{irb:?}");
}
