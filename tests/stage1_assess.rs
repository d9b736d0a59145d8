//! Stage 1 on simulated data: the SA-TR variance flags exactly what the dissertation's guidelines
//! freeze (Table 3.6, §4.1, §4.2, Table 4.9), the Jacobian analysis names the same, and results
//! do not depend on the thread count.

mod common;

use common::*;
use kincal::calib::params::{BoundSettings, Method, parse_selection};
use kincal::calib::robots::Robot;
use kincal::calib::solve::Control;
use kincal::calib::stage1::{AssessResult, AssessSpec, assess};

const HP20D_14: [&str; 14] = [
    "a1", "a2", "a3", "d4", "d6", "theta1", "theta2", "theta3", "theta4", "theta5", "theta6",
    "tool_x", "tool_y", "tool_z",
];
const NONZERO_11: [&str; 11] = [
    "a1", "a2", "a3", "d4", "d6", "theta1", "theta2", "theta3", "theta4", "theta5", "theta6",
];

fn run(r: &Robot, method: Method, names: &[&str], data_seed: u64, seed: u64) -> AssessResult {
    let s = sim(r, method, points_of(&r.name), 0.02, data_seed);
    let meas = measurements(r, &s, method);
    let sel = parse_selection(names, 6).unwrap();
    let spec = AssessSpec {
        seed,
        ..Default::default()
    };
    assess(
        r,
        &meas,
        &sel,
        &BoundSettings::default(),
        &spec,
        Control::default(),
    )
    .unwrap()
}

fn flagged(res: &AssessResult) -> Vec<String> {
    res.params
        .iter()
        .filter(|p| p.flagged)
        .map(|p| p.kind.name())
        .collect()
}

fn names(res: &AssessResult, idx: &[usize]) -> Vec<String> {
    idx.iter().map(|&k| res.params[k].kind.name()).collect()
}

#[test]
fn hp20d_with_all_fourteen_parameters_flags_theta1_d6_theta6_and_tool_z() {
    let r = robot("HP20D");
    for seed in [1, 2, 3] {
        let res = run(&r, Method::ThreeD, &HP20D_14, 10 + seed, seed);
        assert_eq!(
            flagged(&res),
            ["d6", "theta1", "theta6", "tool_z"],
            "seed {seed}"
        );
        let id = &res.at_nominal;
        assert_eq!(names(&res, &id.unidentifiable), ["theta1"]);
        let mut groups: Vec<Vec<String>> =
            id.dependent_groups.iter().map(|g| names(&res, g)).collect();
        groups.sort();
        assert_eq!(
            groups,
            [vec!["d6", "tool_z"], vec!["theta6", "tool_x", "tool_y"]]
        );
        let dh_minus: Vec<String> = dh_minus(&r).names();
        let mut rec = names(&res, &id.recommended);
        rec.sort();
        let mut want = dh_minus.clone();
        want.sort();
        assert_eq!(rec, want, "the recommendation is Table 3.2");
        for p in res.params.iter().filter(|p| !p.flagged) {
            assert!(p.variance < 0.01, "{}: {}", p.kind.name(), p.variance);
        }
    }
}

#[test]
fn mh5_hi_and_mh6_with_their_nonzero_parameters_flag_only_theta1() {
    for (name, method) in [("MH5-Hi", Method::ThreeD), ("MH6", Method::OneD)] {
        let r = robot(name);
        for seed in [1, 2] {
            let res = run(&r, method, &NONZERO_11, 20 + seed, seed);
            assert_eq!(flagged(&res), ["theta1"], "{name} seed {seed}");
            assert!(
                res.at_nominal.recommended.len() == 10 + if method == Method::OneD { 3 } else { 0 }
            );
        }
    }
}

#[test]
fn dh_minus_models_show_no_variance() {
    for (name, method, _) in CASES {
        let r = robot(name);
        let names: Vec<String> = dh_minus(&r).names();
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let res = run(&r, method, &refs, 5, 4);
        assert!(flagged(&res).is_empty(), "{name}: {:?}", flagged(&res));
        for p in &res.params {
            assert!(
                p.variance < 1e-6,
                "{name} {}: {}",
                p.kind.name(),
                p.variance
            );
        }
        assert!(
            res.at_nominal.dependent_groups.is_empty() && res.at_nominal.unidentifiable.is_empty()
        );
    }
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let r = robot("HP20D");
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .unwrap();
    let a = one.install(|| run(&r, Method::ThreeD, &HP20D_14, 3, 9));
    let b = two.install(|| run(&r, Method::ThreeD, &HP20D_14, 3, 9));
    assert_eq!(a.params, b.params);
    assert_eq!(a.solutions, b.solutions);
}

#[test]
fn a_cancelled_assessment_stops_and_says_so() {
    let r = robot("HP20D");
    let s = sim(&r, Method::ThreeD, 87, 0.02, 1);
    let meas = measurements(&r, &s, Method::ThreeD);
    let sel = parse_selection(&HP20D_14, 6).unwrap();
    let flag = std::sync::atomic::AtomicBool::new(true);
    let ctl = Control::new(Some(&flag), None);
    let res = assess(
        &r,
        &meas,
        &sel,
        &BoundSettings::default(),
        &AssessSpec::default(),
        ctl,
    )
    .unwrap();
    assert!(res.cancelled);
    assert!(res.solutions.is_empty(), "no start runs once cancelled");
}
