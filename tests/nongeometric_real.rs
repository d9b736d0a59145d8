//! Real laser-tracker data (`../shared/data/real`): with the pose-dependent joint errors among
//! its candidates, `--model auto` must predict held-out poses at most 0.87 times as far off as
//! the best unbounded geometric fit on the IRB120's reflectors 1 and 2, at most 0.80 times on
//! the Meca500, and never more than 1.05 times anywhere (reflector 3).

#[macro_use]
#[path = "support/shared_data.rs"]
mod shared_data;
#[path = "support/held_out.rs"]
mod held_out;

use held_out::{rms, run};
use kincal::calib::objective::{Objective, Problem};
use kincal::calib::params::{ModelKind, visible_model};
use kincal::calib::robots::{Robot, RobotSpec};
use kincal::calib::stage2;
use kincal::dataset::{Dataset, parse_csv};
use serde_json::{Value, json};

fn real(path: &str) -> std::path::PathBuf {
    std::path::Path::new(shared_data::REAL_DATA).join(path)
}

fn robot(path: &str) -> Robot {
    let spec: RobotSpec = serde_json::from_slice(&std::fs::read(real(path)).unwrap()).unwrap();
    spec.to_robot().unwrap()
}

fn data(path: &str) -> Dataset {
    parse_csv(&std::fs::read(real(path)).unwrap(), usize::MAX).unwrap()
}

/// The best geometric fit: every DH parameter and tool entry the data identifies (the rank
/// analysis at nominal), with the device frame, and bounds too wide to hold any of them.
fn best_geometric(robot: &Robot, cal: &Dataset, val: &Dataset) -> f64 {
    let sel = visible_model(robot, ModelKind::Dh);
    let mut p = Problem::new(robot.geometry(), sel.indices.clone(), cal.measurements())
        .with_objective(Objective::Positions);
    let x0 = vec![0.0; p.dim()];
    let id = stage2::identifiability(&mut p, &x0, &sel.kinds);
    let params: Vec<String> = id
        .recommended
        .iter()
        .filter(|&&k| k < sel.len())
        .map(|&k| sel.kinds[k].name())
        .collect();
    let wide: serde_json::Map<String, Value> = sel
        .kinds
        .iter()
        .map(|k| (k.name(), json!(if k.is_angle() { 20.0 } else { 100.0 })))
        .collect();
    rms(&run(
        robot,
        cal,
        val,
        json!({"params": params, "objective": "positions", "bound_overrides": wide, "tool_bound": 1000.0}),
    ))
}

/// Auto against the best geometric fit: (nominal, geometric, auto) held-out RMS in mm.
fn compare(dir: &str, robot_file: &str, cal: &str, val: &str, most: f64) -> (f64, f64, f64) {
    let robot = robot(&format!("{dir}/{robot_file}"));
    let (cal, val) = (data(&format!("{dir}/{cal}")), data(&format!("{dir}/{val}")));
    let geometric = best_geometric(&robot, &cal, &val);
    let auto = run(&robot, &cal, &val, json!({"model": "auto"}));
    let nominal = auto["validation"]["nominal"]["rms"].as_f64().unwrap();
    let a = rms(&auto);
    let terms: Vec<&str> = auto["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|p| p["name"].as_str())
        .filter(|n| n.starts_with('c') || n.starts_with('h'))
        .collect();
    eprintln!(
        "{dir}/{robot_file}: held-out RMS nominal {nominal:.4} mm, best geometric {geometric:.4} mm, auto {} {a:.4} mm ({:.3}x), pose-dependent terms {terms:?}",
        auto["auto"]["chosen"],
        a / geometric
    );
    assert!(
        a <= most * geometric,
        "{dir}/{robot_file}: auto {a:.4} mm is above {most} times the best geometric fit's {geometric:.4} mm"
    );
    (nominal, geometric, a)
}

#[test]
fn auto_with_joint_errors_beats_the_best_geometric_fit_on_the_irb120() {
    need_shared_data!();
    for (k, most) in [(1, 0.87), (2, 0.87), (3, 1.05)] {
        compare(
            "abb-irb120-faro",
            &format!("robot_smr{k}.json"),
            &format!("smr{k}_data.csv"),
            &format!("smr{k}_validate.csv"),
            most,
        );
    }
}

#[test]
fn auto_with_joint_errors_beats_the_best_geometric_fit_on_the_meca500() {
    need_shared_data!();
    compare(
        "meca500-faro-2023-06",
        "robot.json",
        "data.csv",
        "validate.csv",
        0.80,
    );
}

/// The Meca500's first 120 rows cover one region of the workspace (joint 1 over 44 degrees),
/// the held-out poses both: a harmonic fitted over a small part of its turn would extrapolate
/// wildly, so auto offers none there, and never validates above 1.05 times the geometric fit.
#[test]
fn auto_on_one_region_of_the_workspace_keeps_to_what_the_data_cover() {
    need_shared_data!();
    let dir = "meca500-faro-2023-06";
    let robot = robot(&format!("{dir}/robot.json"));
    let text = std::fs::read_to_string(real(&format!("{dir}/data.csv"))).unwrap();
    let head: String = text.lines().take(121).map(|l| format!("{l}\n")).collect();
    let cal = parse_csv(head.as_bytes(), usize::MAX).unwrap();
    let val = data(&format!("{dir}/validate.csv"));
    let geometric = best_geometric(&robot, &cal, &val);
    let auto = run(&robot, &cal, &val, json!({"model": "auto"}));
    let a = rms(&auto);
    eprintln!(
        "{dir} first 120 rows: best geometric {geometric:.4} mm, auto {} {a:.4} mm",
        auto["auto"]["chosen"]
    );
    let harmonics = auto["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|p| p["name"].as_str().is_some_and(|n| n.starts_with("h1_")))
        .count();
    assert_eq!(
        harmonics, 0,
        "joint 1 spans 44 degrees: no harmonic of it can be known"
    );
    assert!(
        a <= 1.05 * geometric,
        "auto {a:.4} mm against {geometric:.4} mm"
    );
}
