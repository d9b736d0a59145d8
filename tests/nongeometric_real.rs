//! Experiment (temporary): compliance and harmonics on real data.

use kincal::calib::objective::{Objective, Problem};
use kincal::calib::params::ModelKind;
use kincal::calib::robots::{Robot, RobotSpec};
use kincal::calib::solve::Control;
use kincal::calib::stage2;
use kincal::dataset::{Dataset, parse_csv};
use kincal::job::execute::execute;
use kincal::job::prepare::prepare;
use kincal::job::spec::JobSpec;
use serde_json::{Value, json};

fn real(path: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/real")).join(path)
}
fn robot(path: &str) -> Robot {
    let spec: RobotSpec = serde_json::from_slice(&std::fs::read(real(path)).unwrap()).unwrap();
    spec.to_robot().unwrap()
}
fn data(path: &str) -> Dataset {
    parse_csv(&std::fs::read(real(path)).unwrap(), usize::MAX).unwrap()
}
fn run(robot: &Robot, cal: &Dataset, val: &Dataset, request: Value) -> Value {
    let spec: JobSpec = serde_json::from_value(request).unwrap();
    let job = prepare(&spec, robot.clone(), cal)
        .unwrap()
        .with_validation(val.clone())
        .unwrap();
    serde_json::to_value(execute(&job, Control::default()).unwrap()).unwrap()
}
fn identifiable(robot: &Robot, cal: &Dataset, extra: &[String]) -> Vec<String> {
    let mut sel = kincal::calib::params::visible_model(robot, ModelKind::Dh);
    let mut kinds = sel.kinds.clone();
    for e in extra {
        kinds.push(kincal::calib::kinematics::ParamKind::parse(e, robot.joints()).unwrap());
    }
    sel = kincal::calib::params::Selection::new(kinds, robot.joints());
    let mut p = Problem::new(robot.geometry(), sel.indices.clone(), cal.measurements())
        .with_objective(Objective::Positions);
    let x0 = vec![0.0; p.dim()];
    let id = stage2::identifiability(&mut p, &x0, &sel.kinds);
    id.recommended
        .iter()
        .filter(|&&k| k < sel.len())
        .map(|&k| sel.kinds[k].name())
        .collect()
}

#[test]
#[ignore]
fn experiment() {
    for (dir, rf, c, v) in [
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
            "meca500-faro-2023-06",
            "robot.json",
            "data.csv",
            "validate.csv",
        ),
    ] {
        let r = robot(&format!("{dir}/{rf}"));
        let cal = data(&format!("{dir}/{c}"));
        let val = data(&format!("{dir}/{v}"));
        let comp: Vec<String> = ["c2", "c3"].iter().map(|s| s.to_string()).collect();
        let mut harm = Vec::new();
        for j in 1..=3 {
            for k in 1..=2 {
                harm.push(format!("h{j}_s{k}"));
                harm.push(format!("h{j}_c{k}"));
            }
        }
        let both: Vec<String> = comp.iter().chain(harm.iter()).cloned().collect();
        for (label, extra) in [
            ("geo", vec![]),
            ("comp", comp.clone()),
            ("harm", harm.clone()),
            ("both", both.clone()),
        ] {
            let params = identifiable(&r, &cal, &extra);
            let wide: serde_json::Map<String, Value> = params
                .iter()
                .map(|p| {
                    (
                        p.clone(),
                        json!(if p.starts_with('c') {
                            1000.0
                        } else if p.starts_with('h') {
                            5.0
                        } else {
                            50.0
                        }),
                    )
                })
                .collect();
            let doc = run(
                &r,
                &cal,
                &val,
                json!({"params": params, "objective": "positions", "bound_overrides": wide, "tool_bound": 500.0}),
            );
            let missing: Vec<&String> = extra.iter().filter(|e| !params.contains(e)).collect();
            eprintln!(
                "{dir}/{rf} {label}: {} params, val {:.4} mm (dropped {:?})",
                params.len(),
                doc["validation"]["calibrated"]["rms"].as_f64().unwrap(),
                missing
            );
        }
    }
}
