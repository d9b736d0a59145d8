//! Several reflectors per pose: a `target` column or one positions file per target, each target
//! with its own offset (`tool2_x..`), all fitted together with the robot's errors.
//!
//! Synthetic: the offsets and DH errors of a simulated three-reflector tool are recovered.
//! Real (ABB IRB120, three reflectors on the tool): the three together are judged against each
//! single reflector on the same 782 held-out poses of the whole tool.

#[macro_use]
#[path = "support/shared_data.rs"]
mod shared_data;
#[path = "support/held_out.rs"]
mod held_out;

use held_out::{rms, run};
use kincal::calib::kinematics::{Frames, frames_into_target};
use kincal::calib::robots::{Robot, RobotSpec, find_preset};
use kincal::calib::solve::Control;
use kincal::dataset::{Dataset, ParseOptions, parse_csv, parse_paired_targets};
use kincal::job::execute::execute;
use kincal::job::prepare::prepare;
use kincal::job::spec::JobSpec;
use serde_json::{Value, json};
use std::path::PathBuf;

fn real(path: &str) -> PathBuf {
    let p = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/data/real/abb-irb120-faro"
    ))
    .join(path);
    assert!(
        p.exists(),
        "{} is missing: these tests need the shared real data sets beside the checkout",
        p.display()
    );
    p
}

fn read(path: &str) -> String {
    std::fs::read_to_string(real(path)).unwrap()
}

fn robot_file(path: &str) -> Robot {
    let spec: RobotSpec = serde_json::from_str(&read(path)).unwrap();
    spec.to_robot().unwrap()
}

/// The three reflectors' CSVs of one split as one file with a `target` column, pose by pose,
/// the reflector `first` taking the tool point's place.
fn combined(part: &str, first: usize) -> Dataset {
    let files: Vec<Vec<String>> = (1..=3)
        .map(|k| {
            read(&format!("smr{k}_{part}.csv"))
                .lines()
                .map(str::to_string)
                .collect()
        })
        .collect();
    let mut order: Vec<usize> = vec![first];
    order.extend((1..=3).filter(|&k| k != first));
    let mut text = format!("{},target\n", files[0][0]);
    for (i, pose) in files[0].iter().enumerate().skip(1) {
        for &k in &order {
            let row = &files[k - 1][i];
            assert_eq!(
                row.split(',').take(6).collect::<Vec<_>>(),
                pose.split(',').take(6).collect::<Vec<_>>(),
                "the reflectors' rows share their poses"
            );
            text.push_str(&format!("{row},smr{k}\n"));
        }
    }
    parse_csv(text.as_bytes(), usize::MAX).unwrap()
}

fn single(part: &str, k: usize) -> Dataset {
    parse_csv(read(&format!("smr{k}_{part}.csv")).as_bytes(), usize::MAX).unwrap()
}

/// The held-out RMS of each reflector (the `test` column carries the target's label).
fn per_target(doc: &Value) -> Vec<(String, f64)> {
    doc["validation"]["per_test"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| {
            (
                t["test"].as_str().unwrap().to_string(),
                t["calibrated"]["rms"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn with_test_column(d: &Dataset) -> Dataset {
    let mut d = d.clone();
    d.test = d.target.clone();
    d
}

#[test]
fn three_reflectors_together_calibrate_the_tool_at_least_as_well_as_the_best_single_one() {
    need_shared_data!();
    let base = robot_file("robot_smr1.json");
    // All three together, model auto: one DH geometry, three offsets, one tracker frame.
    let all = run(
        &base,
        &combined("data", 1),
        &with_test_column(&combined("validate", 1)),
        json!({"model": "auto"}),
    );
    let together = rms(&all);
    let targets = all["targets"].as_array().unwrap();
    assert_eq!(targets.len(), 3);
    assert_eq!(
        targets[1]["parameters"],
        json!(["tool2_x", "tool2_y", "tool2_z"])
    );
    // Reflector 2 sits about 150 mm from reflector 1 (the rigid tool): the fitted offsets agree.
    let off = |t: &Value, k: &str| {
        [
            t[k]["x"].as_f64().unwrap(),
            t[k]["y"].as_f64().unwrap(),
            t[k]["z"].as_f64().unwrap(),
        ]
    };
    let (o1, o2) = (
        off(&targets[0], "calibrated"),
        off(&targets[1], "calibrated"),
    );
    let d12 = ((o1[0] - o2[0]).powi(2) + (o1[1] - o2[1]).powi(2) + (o1[2] - o2[2]).powi(2)).sqrt();
    assert!(
        (d12 - 150.35).abs() < 0.5,
        "reflectors 1-2 are {d12:.3} mm apart in the fit"
    );
    println!(
        "all three reflectors, model auto ({}): held-out RMS {together:.4} mm over the 3 x 782 points; per reflector {:?}",
        all["auto"]["chosen"],
        per_target(&all)
    );

    // Each reflector alone (model auto on its own 200 poses), then the tool's other two
    // reflectors placed on that calibrated robot from the same training poses, all judged on
    // the same held-out poses of the whole tool.
    let mut best = f64::INFINITY;
    for k in 1..=3 {
        let one = run(
            &robot_file(&format!("robot_smr{k}.json")),
            &single("data", k),
            &single("validate", k),
            json!({"model": "auto"}),
        );
        let own = rms(&one);
        let spec: RobotSpec = serde_json::from_value(one["calibrated_robot"].clone()).unwrap();
        let cal = spec.to_robot().unwrap();
        let placed = run(
            &cal,
            &combined("data", k),
            &with_test_column(&combined("validate", k)),
            json!({"params": ["tool2_x", "tool2_y", "tool2_z", "tool3_x", "tool3_y", "tool3_z"], "objective": "positions"}),
        );
        let whole = rms(&placed);
        println!(
            "reflector {k} alone ({}): held-out RMS {own:.4} mm on its own reflector, {whole:.4} mm on the whole tool {:?}",
            one["auto"]["chosen"],
            per_target(&placed)
        );
        best = best.min(whole);
    }
    // Auto's own rule takes the smallest set within PARSIMONY of the best cross-validated
    // error, so two choices on different data can differ by that much either way.
    let slack = 1.0 + kincal::calib::auto::PARSIMONY;
    assert!(
        together <= best * slack,
        "all three reflectors validate at {together:.4} mm on the tool's held-out poses, worse than the best single reflector's {best:.4} mm by more than auto's parsimony"
    );
}

#[test]
fn the_raw_tracker_files_read_as_one_joints_file_and_three_positions_files() {
    need_shared_data!();
    let names = [
        "4-DataProcess__Input__measured_SMR_1.txt",
        "4-DataProcess__Input__measured_SMR_2.txt",
        "4-DataProcess__Input__measured_SMR_3.txt",
    ];
    let bytes: Vec<Vec<u8>> = names
        .iter()
        .map(|n| std::fs::read(real(&format!("raw/{n}"))).unwrap())
        .collect();
    let parts: Vec<(&str, &[u8])> = names
        .iter()
        .zip(&bytes)
        .map(|(n, b)| (*n, b.as_slice()))
        .collect();
    let joints = std::fs::read(real("raw/4-DataProcess__Input__measured_joints.txt")).unwrap();
    let d = parse_paired_targets(
        ("joints", &joints),
        &parts,
        &ParseOptions::default(),
        usize::MAX,
    )
    .unwrap();
    assert_eq!(d.points(), 3000);
    assert_eq!(d.target_labels(), ["1", "2", "3"]);
    let m = d.measurements();
    assert_eq!((m.targets(), m.distinct_poses()), (3, 1000));
    // Rows of one pose on different targets are different points, never a zero-length pair.
    assert_eq!(m.same_pose_pairs(), 0);
    assert_eq!(d.lines[..6], [1, 1, 1, 2, 2, 2]);
    // A positions file with a row too few is refused with its place.
    let short: Vec<u8> = bytes[1][..bytes[1].len() - 1]
        .rsplitn(2, |&b| b == b'\n')
        .nth(1)
        .unwrap()
        .to_vec();
    let parts2: Vec<(&str, &[u8])> = vec![
        (names[0], &bytes[0]),
        (names[1], &short),
        (names[2], &bytes[2]),
    ];
    let e = parse_paired_targets(
        ("joints", &joints),
        &parts2,
        &ParseOptions::default(),
        usize::MAX,
    )
    .unwrap_err();
    assert!(e.to_string().contains("no partner"), "{e}");
}

/// A simulated three-reflector tool on the HP20D with DH errors: the offsets placed from the
/// data, then fitted with the errors, come back to the truth.
#[test]
fn simulated_reflector_offsets_and_dh_errors_are_recovered() {
    let mut truth = find_preset("HP20D").unwrap();
    truth.targets = vec![[80.0, 60.0, 150.0], [-60.0, 90.0, 110.0]];
    let mut g = truth.geometry();
    // a2 +0.8 mm, theta3 +0.05 deg, d4 -0.6 mm
    g.values[4 + 1] += 0.8;
    g.values[8 + 3] += 0.05f64.to_radians();
    g.values[12] -= 0.6;
    let mut text = String::from("q1,q2,q3,q4,q5,q6,x,y,z,target\n");
    let mut f = Frames::with_joints(6);
    let (r, t) = (
        kincal::calib::kinematics::rot_z(0.4),
        nalgebra::Vector3::new(2000.0, 500.0, -300.0),
    );
    for i in 0..60 {
        let q: Vec<f64> = (0..6)
            .map(|j| {
                let h = (i as u64 * 6 + j as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40;
                (h % 1000) as f64 / 1000.0 * 100.0 - 50.0
            })
            .collect();
        let qr: Vec<f64> = q.iter().map(|v| v.to_radians()).collect();
        for k in 0..3 {
            frames_into_target(&g, &qr, k, &mut f);
            let m = r.transpose() * (f.point - t);
            let qs: Vec<String> = q.iter().map(|v| v.to_string()).collect();
            text.push_str(&format!(
                "{},{},{},{},{}\n",
                qs.join(","),
                m.x,
                m.y,
                m.z,
                ["a", "b", "c"][k]
            ));
        }
    }
    let data = parse_csv(text.as_bytes(), usize::MAX).unwrap();
    let mut robot = find_preset("HP20D").unwrap();
    robot.targets.clear();
    let spec: JobSpec = serde_json::from_value(json!({
        "params": ["a2", "theta3", "d4", "tool_x", "tool_y", "tool_z", "tool2_x", "tool2_y", "tool2_z", "tool3_x", "tool3_y", "tool3_z"],
        "objective": "positions",
    }))
    .unwrap();
    let job = prepare(&spec, robot.clone(), &data).unwrap();
    let doc = serde_json::to_value(execute(&job, Control::default()).unwrap()).unwrap();
    let est = |name: &str| {
        doc["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == name)
            .unwrap()["delta"]
            .as_f64()
            .unwrap()
    };
    assert!((est("a2") - 0.8).abs() < 1e-4, "a2 {}", est("a2"));
    assert!(
        (est("theta3") - 0.05).abs() < 1e-6,
        "theta3 {}",
        est("theta3")
    );
    assert!((est("d4") + 0.6).abs() < 1e-4, "d4 {}", est("d4"));
    let cal = &doc["targets"];
    for (k, want) in truth.targets.iter().enumerate() {
        for (a, axis) in ["x", "y", "z"].iter().enumerate() {
            let v = cal[k + 1]["calibrated"][axis].as_f64().unwrap();
            assert!(
                (v - want[a]).abs() < 1e-4,
                "target {} {axis}: {v} vs {}",
                k + 2,
                want[a]
            );
        }
    }
    assert_eq!(cal[1]["target"], "b");
    assert_eq!(
        doc["calibrated_robot"]["targets"].as_array().unwrap().len(),
        2
    );

    // The distances objective sees the same: pairs across targets of one pose included.
    let spec: JobSpec = serde_json::from_value(json!({"params": ["a2", "theta3", "d4", "tool2_x", "tool2_y", "tool2_z", "tool3_x", "tool3_y", "tool3_z"]})).unwrap();
    let doc = execute(
        &prepare(&spec, robot.clone(), &data).unwrap(),
        Control::default(),
    )
    .unwrap();
    let rms = doc.stage2().expect("a Stage 2 result").rms_after_mm;
    assert!(rms < 1e-6, "{rms}");

    // A parameter of a target the data does not have is refused by name.
    let spec: JobSpec = serde_json::from_value(json!({"params": ["a2", "tool4_x"]})).unwrap();
    let e = prepare(&spec, robot, &data).unwrap_err().to_string();
    assert!(e.contains("tool4_x") && e.contains("3 targets"), "{e}");
}
