//! Shared helpers for the core's integration tests: simulated presets in core units.
#![allow(dead_code)]

use kincal::calib::objective::Measurements;
use kincal::calib::params::{BoundSettings, Method, ModelKind, Selection, build_model};
use kincal::calib::robots::{Robot, find_preset};
use kincal::calib::solve::{Control, Settings, SolverKind};
use kincal::calib::stage2::{Stage2Input, Stage2Result, calibrate};
use kincal::calib::synth::{SimSpec, Simulation, simulate};

pub fn robot(name: &str) -> Robot {
    find_preset(name).unwrap()
}

pub fn sim(robot: &Robot, method: Method, points: usize, noise: f64, seed: u64) -> Simulation {
    simulate(robot, &SimSpec::new(method, points, noise, seed)).unwrap()
}

pub fn measurements(robot: &Robot, sim: &Simulation, method: Method) -> Measurements {
    let n = robot.joints();
    match method {
        Method::ThreeD => {
            Measurements::three_d(n, sim.calibration.q.clone(), sim.calibration.values.clone())
        }
        Method::OneD => {
            Measurements::one_d(n, sim.calibration.q.clone(), sim.calibration.values.clone())
        }
    }
}

pub fn dh_minus(robot: &Robot) -> Selection {
    build_model(robot, ModelKind::DhMinus, robot.name == "HP20D").selection
}

pub fn solve(
    robot: &Robot,
    meas: &Measurements,
    sel: &Selection,
    solver: SolverKind,
) -> Stage2Result {
    solve_by(
        robot,
        meas,
        sel,
        solver,
        kincal::calib::objective::Objective::Distances,
    )
}

/// `solve` with the objective given.
pub fn solve_by(
    robot: &Robot,
    meas: &Measurements,
    sel: &Selection,
    solver: SolverKind,
    objective: kincal::calib::objective::Objective,
) -> Stage2Result {
    let bounds = BoundSettings::default();
    let input = Stage2Input {
        robot,
        meas,
        selection: sel,
        bounds: &bounds,
        solver,
        settings: Settings::default(),
        objective,
        relax_points_rule: false,
    };
    calibrate(&input, Control::default()).unwrap()
}

/// True delta of each selected parameter (core units) in a simulation.
pub fn true_deltas(sim: &Simulation, sel: &Selection) -> Vec<f64> {
    sel.kinds
        .iter()
        .map(|k| {
            sim.errors
                .iter()
                .find(|(e, _)| e == k)
                .map(|(_, d)| *d)
                .unwrap_or(0.0)
        })
        .collect()
}

/// The case of each robot in the dissertation: (preset, method, noise of its device).
pub const CASES: [(&str, Method, f64); 3] = [
    ("HP20D", Method::ThreeD, 0.02),
    ("MH5-Hi", Method::ThreeD, 0.016),
    ("MH6", Method::OneD, 0.02),
];

pub fn points_of(name: &str) -> usize {
    match name {
        "HP20D" => 87,
        "MH5-Hi" => 71,
        _ => 105,
    }
}
