//! Real laser-tracker measurements (`../shared/data/real`): `--model auto` must come within 10%
//! of a fit of the identifiable full DH set on the held-out split, computed here from scratch;
//! 1DCAL on a virtual encoder must never validate worse than the nominal robot, and auto on it
//! must come within 25% of the best identifiable 1D fit; the positions objective must calibrate
//! as well as distances; Stage 1 runs on the positions objective.

#[macro_use]
#[path = "support/shared_data.rs"]
mod shared_data;

use kincal::calib::objective::{Objective, Problem};
use kincal::calib::params::{ModelKind, build_model};
use kincal::calib::robots::{Robot, RobotSpec};
use kincal::calib::solve::Control;
use kincal::calib::stage2;
use kincal::dataset::{Dataset, parse_csv};
use kincal::job::execute::execute;
use kincal::job::prepare::prepare;
use kincal::job::spec::JobSpec;
use serde_json::Value;
use std::path::PathBuf;

fn real(path: &str) -> PathBuf {
    let p = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/real")).join(path);
    assert!(
        p.exists(),
        "{} is missing: these tests need the shared real data sets beside the checkout",
        p.display()
    );
    p
}

fn robot(path: &str) -> Robot {
    let spec: RobotSpec = serde_json::from_slice(&std::fs::read(real(path)).unwrap()).unwrap();
    spec.to_robot().unwrap()
}

fn data(path: &str) -> Dataset {
    parse_csv(&std::fs::read(real(path)).unwrap(), usize::MAX).unwrap()
}

fn spec(json: Value) -> JobSpec {
    serde_json::from_value(json).unwrap()
}

/// Runs a Stage 2 job and returns its document with the validation on `val`.
fn run(robot: &Robot, cal: &Dataset, val: &Dataset, request: Value) -> Value {
    let job = prepare(&spec(request), robot.clone(), cal)
        .unwrap()
        .with_validation(val.clone())
        .unwrap();
    serde_json::to_value(execute(&job, Control::default()).unwrap()).unwrap()
}

fn val_rms(doc: &Value) -> f64 {
    doc["validation"]["calibrated"]["rms"].as_f64().unwrap()
}

/// The names of the parameters of `sel` that the rank analysis of `p` at `x0` recommends.
fn recommended(p: &mut Problem, x0: &[f64], sel: &kincal::calib::params::Selection) -> Vec<String> {
    let id = stage2::identifiability(p, x0, &sel.kinds);
    id.recommended
        .iter()
        .filter(|&&k| k < sel.len())
        .map(|&k| sel.kinds[k].name())
        .collect()
}

/// The reference: every DH parameter and the tool position the data can see, reduced to full
/// rank by the Jacobian analysis at nominal, fitted with the device frame.
fn identifiable_set(robot: &Robot, cal: &Dataset) -> Vec<String> {
    let sel = kincal::calib::params::visible_model(robot, ModelKind::Dh);
    let mut p = Problem::new(robot.geometry(), sel.indices.clone(), cal.measurements())
        .with_objective(Objective::Positions);
    let x0 = vec![0.0; p.dim()];
    recommended(&mut p, &x0, &sel)
}

fn auto_against_reference(dir: &str, robot_file: &str, cal: &str, val: &str) -> (f64, f64, f64) {
    let robot = robot(&format!("{dir}/{robot_file}"));
    let cal = data(&format!("{dir}/{cal}"));
    let val = data(&format!("{dir}/{val}"));
    let params = identifiable_set(&robot, &cal);
    let reference = run(
        &robot,
        &cal,
        &val,
        serde_json::json!({"params": params, "objective": "positions"}),
    );
    let auto = run(&robot, &cal, &val, serde_json::json!({"model": "auto"}));
    let nominal = auto["validation"]["nominal"]["rms"].as_f64().unwrap();
    let (r, a) = (val_rms(&reference), val_rms(&auto));
    eprintln!(
        "{dir}/{robot_file}: nominal {nominal:.4} mm, identifiable set ({} parameters) {r:.4} mm, auto {} ({} parameters) {a:.4} mm",
        params.len(),
        auto["auto"]["chosen"],
        auto["parameters"].as_array().unwrap().len()
    );
    assert!(
        a <= 1.10 * r,
        "auto {a:.4} mm is more than 10% above the identifiable set's {r:.4} mm"
    );
    assert!(a < nominal, "auto {a} must beat nominal {nominal}");
    // The choice is made from the calibration data alone: the same without a validation set.
    let job = prepare(&spec(serde_json::json!({"model": "auto"})), robot, &cal).unwrap();
    let blind = serde_json::to_value(execute(&job, Control::default()).unwrap()).unwrap();
    assert_eq!(blind["auto"], auto["auto"]);
    (nominal, r, a)
}

#[test]
fn auto_on_the_meca500_comes_within_10_percent_of_the_identifiable_set() {
    need_shared_data!();
    auto_against_reference(
        "meca500-faro-2023-06",
        "robot.json",
        "data.csv",
        "validate.csv",
    );
}

#[test]
fn auto_on_each_irb120_reflector_comes_within_10_percent_of_the_identifiable_set() {
    need_shared_data!();
    for k in 1..=3 {
        auto_against_reference(
            "abb-irb120-faro",
            &format!("robot_smr{k}.json"),
            &format!("smr{k}_data.csv"),
            &format!("smr{k}_validate.csv"),
        );
    }
}

#[test]
fn auto_on_few_real_poses_may_go_below_the_points_rule_and_says_so() {
    need_shared_data!();
    // 24 poses of the IRB120: the explicit full model is refused by the twice-the-unknowns
    // rule; auto fits what cross-validation supports and still beats nominal on 782 poses.
    let dir = "abb-irb120-faro";
    let robot = robot(&format!("{dir}/robot_smr1.json"));
    let all = data(&format!("{dir}/smr1_data.csv"));
    let head = format!(
        "q1,q2,q3,q4,q5,q6,x,y,z\n{}",
        (0..24)
            .map(|i| {
                let q = all.q_row(i);
                let v = &all.values[3 * i..3 * i + 3];
                format!(
                    "{},{},{},{},{},{},{},{},{}\n",
                    q[0], q[1], q[2], q[3], q[4], q[5], v[0], v[1], v[2]
                )
            })
            .collect::<String>()
    );
    let cal = parse_csv(head.as_bytes(), usize::MAX).unwrap();
    let val = data(&format!("{dir}/smr1_validate.csv"));
    let params = identifiable_set(&robot, &cal);
    let refused = prepare(
        &spec(serde_json::json!({"params": params})),
        robot.clone(),
        &cal,
    )
    .unwrap_err()
    .to_string();
    assert!(refused.contains("twice the unknowns"), "{refused}");
    let auto = run(&robot, &cal, &val, serde_json::json!({"model": "auto"}));
    let nominal = auto["validation"]["nominal"]["rms"].as_f64().unwrap();
    eprintln!(
        "24 poses: nominal {nominal:.4}, auto {} {:.4}; {}",
        auto["auto"]["chosen"],
        val_rms(&auto),
        auto["auto"]["below_points_rule"]
    );
    assert!(val_rms(&auto) < nominal);
    let n = auto["parameters"].as_array().unwrap().len();
    if 2 * n > 24 {
        let b = &auto["auto"]["below_points_rule"];
        assert_eq!(b["poses"], 24);
        assert_eq!(b["short_by"], 2 * n - 24);
    } else {
        assert!(auto["auto"]["below_points_rule"].is_null());
    }
}

/// Radial distances from the measured points to a virtual encoder at their centroid + `offset`.
fn virtual_1d_at(cal: &Dataset, offset: [f64; 3]) -> Dataset {
    let n = cal.points();
    let mut c = [0.0; 3];
    for i in 0..n {
        for (k, ck) in c.iter_mut().enumerate() {
            *ck += cal.values[3 * i + k] / n as f64;
        }
    }
    let e: Vec<f64> = c.iter().zip(offset).map(|(c, o)| c + o).collect();
    let mut csv = String::from("q1,q2,q3,q4,q5,q6,r\n");
    for i in 0..n {
        let q = cal.q_row(i);
        let v = &cal.values[3 * i..3 * i + 3];
        let r = ((v[0] - e[0]).powi(2) + (v[1] - e[1]).powi(2) + (v[2] - e[2]).powi(2)).sqrt();
        csv += &format!(
            "{},{},{},{},{},{},{r}\n",
            q[0], q[1], q[2], q[3], q[4], q[5]
        );
    }
    parse_csv(csv.as_bytes(), usize::MAX).unwrap()
}

/// Radial distances from the measured points to a virtual encoder 540 mm from their centroid.
fn virtual_1d(cal: &Dataset) -> Dataset {
    virtual_1d_at(cal, [540.0 / 3f64.sqrt(); 3])
}

/// The parameters of `kind` (with the tool, less what no distance can see) that radial data
/// identify: the rank analysis of the radial Jacobian at nominal, the encoder located first.
fn identifiable_1d(robot: &Robot, cal: &Dataset, kind: ModelKind) -> Vec<String> {
    let sel = kincal::calib::params::visible_model(robot, kind);
    let meas = cal.measurements();
    let (encoder, _) = stage2::locate_encoder(robot, &meas).unwrap();
    let mut p = Problem::new(robot.geometry(), sel.indices.clone(), meas);
    let mut x0 = vec![0.0; p.dim()];
    x0[sel.len()..].copy_from_slice(encoder.as_slice());
    recommended(&mut p, &x0, &sel)
}

/// 1D auto on the encoder at the centroid + `offset` against the best identifiable 1D fit: the
/// parameters the radial data identify of DH(-)(-), DH(-) and the full DH model (each with the
/// tool), fitted on the radii, the best of the three on the held-out 3D points. Returns
/// (nominal, best identifiable fit, auto), mm.
fn auto_1d_against_identifiable(
    dir: &str,
    robot_file: &str,
    cal: &str,
    val: &str,
    offset: [f64; 3],
) -> (f64, f64, f64) {
    let robot = robot(&format!("{dir}/{robot_file}"));
    let cal = virtual_1d_at(&data(&format!("{dir}/{cal}")), offset);
    let val = data(&format!("{dir}/{val}"));
    let fits: Vec<(&str, usize, f64)> = [
        ("DH(-)(-)", ModelKind::DhMinusMinus),
        ("DH(-)", ModelKind::DhMinus),
        ("DH", ModelKind::Dh),
    ]
    .into_iter()
    .map(|(name, kind)| {
        let params = identifiable_1d(&robot, &cal, kind);
        let doc = run(&robot, &cal, &val, serde_json::json!({ "params": params }));
        (name, params.len(), val_rms(&doc))
    })
    .collect();
    let best = fits.iter().map(|f| f.2).fold(f64::INFINITY, f64::min);
    let auto = run(&robot, &cal, &val, serde_json::json!({ "model": "auto" }));
    let nominal = auto["validation"]["nominal"]["rms"].as_f64().unwrap();
    let a = val_rms(&auto);
    let listed: Vec<String> = fits
        .iter()
        .map(|(name, n, v)| format!("{name} ({n} parameters) {v:.4}"))
        .collect();
    eprintln!(
        "{dir}/{robot_file} 1D, encoder at the centroid + {offset:?} mm: nominal {nominal:.4} mm, identifiable 1D fits {}, auto {} {a:.4} mm ({:.2}x the best)",
        listed.join(", "),
        auto["auto"]["chosen"],
        a / best
    );
    (nominal, best, a)
}

#[test]
fn auto_1dcal_on_a_virtual_encoder_never_validates_worse_than_nominal() {
    need_shared_data!();
    for (dir, robot_file, cal, val) in [
        (
            "abb-irb120-faro",
            "robot_smr1.json",
            "smr1_data.csv",
            "smr1_validate.csv",
        ),
        (
            "abb-irb120-faro",
            "robot_smr2.json",
            "smr2_data.csv",
            "smr2_validate.csv",
        ),
        (
            "abb-irb120-faro",
            "robot_smr3.json",
            "smr3_data.csv",
            "smr3_validate.csv",
        ),
        (
            "meca500-faro-2023-06",
            "robot.json",
            "data.csv",
            "validate.csv",
        ),
    ] {
        let robot = robot(&format!("{dir}/{robot_file}"));
        let cal = virtual_1d(&data(&format!("{dir}/{cal}")));
        let val = data(&format!("{dir}/{val}"));
        let doc = run(&robot, &cal, &val, serde_json::json!({"model": "auto"}));
        let nominal = doc["validation"]["nominal"]["rms"].as_f64().unwrap();
        eprintln!(
            "{dir} 1D: nominal {nominal:.4} mm, auto {} {:.4} mm on held-out 3D points",
            doc["auto"]["chosen"],
            val_rms(&doc)
        );
        assert!(
            val_rms(&doc) <= nominal * (1.0 + 1e-9),
            "{dir}: 1D auto {} validates worse than nominal {nominal}",
            val_rms(&doc)
        );
    }
}

/// The encoder of issue 25: off the centroid by (400, 300, -200) mm.
const ENCODER_OFFSET: [f64; 3] = [400.0, 300.0, -200.0];

#[test]
fn auto_1dcal_on_the_meca500_comes_within_25_percent_of_the_best_identifiable_1d_fit() {
    need_shared_data!();
    let (nominal, best, auto) = auto_1d_against_identifiable(
        "meca500-faro-2023-06",
        "robot.json",
        "data.csv",
        "validate.csv",
        ENCODER_OFFSET,
    );
    assert!(
        auto <= 1.25 * best,
        "1D auto {auto:.4} mm is more than 1.25x the best identifiable 1D fit's {best:.4} mm"
    );
    assert!(auto < nominal, "1D auto {auto} must beat nominal {nominal}");
}

#[test]
fn auto_1dcal_on_each_irb120_reflector_comes_within_25_percent_of_the_best_identifiable_1d_fit() {
    need_shared_data!();
    for k in 1..=3 {
        let (nominal, best, auto) = auto_1d_against_identifiable(
            "abb-irb120-faro",
            &format!("robot_smr{k}.json"),
            &format!("smr{k}_data.csv"),
            &format!("smr{k}_validate.csv"),
            ENCODER_OFFSET,
        );
        assert!(
            auto <= 1.25 * best,
            "reflector {k}: 1D auto {auto:.4} mm is more than 1.25x the best identifiable 1D fit's {best:.4} mm"
        );
        assert!(
            auto < nominal,
            "reflector {k}: 1D auto {auto} must beat nominal {nominal}"
        );
    }
}

#[test]
fn positions_and_distances_calibrate_real_data_alike() {
    need_shared_data!();
    let dir = "abb-irb120-faro";
    let robot = robot(&format!("{dir}/robot_smr1.json"));
    let cal = data(&format!("{dir}/smr1_data.csv"));
    let val = data(&format!("{dir}/smr1_validate.csv"));
    let params = identifiable_set(&robot, &cal);
    let mut rms = Vec::new();
    for o in ["distances", "positions"] {
        let doc = run(
            &robot,
            &cal,
            &val,
            serde_json::json!({"params": params, "objective": o}),
        );
        assert_eq!(doc["objective"], o);
        assert_eq!(doc["converged"], true, "{o}: {}", doc["termination"]);
        rms.push(val_rms(&doc));
        if o == "positions" {
            let f = doc["frame"]["values"].as_array().unwrap();
            assert_eq!(f.len(), 6);
            assert_eq!(f[0]["name"], "frame_x");
        }
    }
    eprintln!(
        "IRB120 smr1 identifiable set: distances {:.4} mm, positions {:.4} mm",
        rms[0], rms[1]
    );
    assert!((rms[1] - rms[0]).abs() <= 0.05 * rms[0], "{rms:?}");
}

#[test]
fn stage1_on_the_meca500_uses_positions_and_flags_what_distances_cannot_see() {
    need_shared_data!();
    let dir = "meca500-faro-2023-06";
    let robot = robot(&format!("{dir}/robot.json"));
    let cal = data(&format!("{dir}/data.csv"));
    let params = build_model(&robot, ModelKind::Dh, true).selection.names();
    let job = prepare(
        &spec(serde_json::json!({"params": params, "stage": "assess", "starts": 50, "seed": 3})),
        robot,
        &cal,
    )
    .unwrap();
    let doc = serde_json::to_value(execute(&job, Control::default()).unwrap()).unwrap();
    eprintln!(
        "Meca500 Stage 1 ({} parameters): {} ms, flagged {}",
        params.len(),
        doc["elapsed_ms"],
        doc["flagged"]
    );
    assert_eq!(doc["objective"], "positions");
    let flagged: Vec<&str> = doc["flagged"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for p in ["theta1", "tool_rx", "tool_ry", "tool_rz"] {
        assert!(flagged.contains(&p), "{p} should be flagged: {flagged:?}");
    }
    // Every solution reaches the same minimum: the starts end where the global search says.
    let costs: Vec<f64> = doc["solutions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["cost"].as_f64().unwrap())
        .collect();
    let best = costs.iter().cloned().fold(f64::INFINITY, f64::min);
    let near = costs.iter().filter(|c| **c <= best * 1.01).count();
    assert!(
        near * 10 >= costs.len() * 9,
        "only {near} of {} starts reached the minimum",
        costs.len()
    );
    // Parameters the Jacobian recommends and nothing flags: the two agree on the identifiable.
    let rec: Vec<&str> = doc["identifiability"]["recommended"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert!(!rec.contains(&"theta1"));
}
