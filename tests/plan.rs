//! The proof of `kincal plan`: Monte Carlo calibrations at planned poses and at random poses in
//! the same joint limits, with the same noise and random true errors. Stage 2 fits each trial;
//! the validation error is the RMS distance between calibrated and true tool points at held-out
//! poses after the best rigid alignment (the validation's alignment test). The planned poses
//! must do clearly better, and the planner's prediction must match what the trials show.

use kincal::calib::kinematics::{Geometry, rot_y, rot_z, tool_point};
use kincal::calib::objective::{Measurements, Objective};
use kincal::calib::params::{BoundSettings, Method, ModelKind, Selection, build_model};
use kincal::calib::plan::{Goal, PlanResult, PlanSpec, default_limits, plan};
use kincal::calib::rigid::fit_rigid;
use kincal::calib::robots::{Robot, find_preset};
use kincal::calib::solve::{Control, Settings, SolverKind};
use kincal::calib::stage2::{Stage2Input, calibrate};
use kincal::calib::synth::{Device, measure_at};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

const NOISE_MM: f64 = 0.02;
const HELD_OUT: usize = 100;
/// Trials per design (each one Stage 2 fit at the planned and one at random poses).
const TRIALS: usize = 600;

fn random_poses(limits: &[[f64; 2]], count: usize, rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..count)
        .flat_map(|_| {
            limits
                .iter()
                .map(|[a, b]| rng.gen_range(*a..=*b))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// Random true errors within +-0.5 mm and +-0.3 degrees on the selected parameters.
fn random_truth(robot: &Robot, sel: &Selection, rng: &mut ChaCha8Rng) -> Geometry {
    let mut g = robot.geometry();
    for (k, &idx) in sel.kinds.iter().zip(&sel.indices) {
        let w = if k.is_angle() {
            0.3f64.to_radians()
        } else {
            0.5
        };
        g.values[idx] += rng.gen_range(-w..w);
    }
    g
}

/// Mean squared aligned error (mm^2) of `calibrated` against `truth` at poses `q`.
fn aligned_mse(calibrated: &Geometry, truth: &Geometry, q: &[f64]) -> f64 {
    let n = truth.joints;
    let a: Vec<Vector3<f64>> = q
        .chunks_exact(n)
        .map(|x| tool_point(calibrated, x))
        .collect();
    let b: Vec<Vector3<f64>> = q.chunks_exact(n).map(|x| tool_point(truth, x)).collect();
    let t = fit_rigid(&a, &b).unwrap();
    a.iter()
        .zip(&b)
        .map(|(p, m)| (t.apply(p) - m).norm_squared())
        .sum::<f64>()
        / a.len() as f64
}

struct Setup<'a> {
    robot: &'a Robot,
    sel: &'a Selection,
    method: Method,
    objective: Objective,
    encoder: Option<Vector3<f64>>,
}

/// One trial's validation MSE for calibration poses `q`.
fn trial(s: &Setup<'_>, q: &[f64], rng: &mut ChaCha8Rng) -> f64 {
    let n = s.robot.joints();
    let truth = random_truth(s.robot, s.sel, rng);
    let device = match s.encoder {
        Some(e) => Device::Encoder(e),
        None => {
            let r = rot_z(rng.gen_range(-3.0..3.0)) * rot_y(rng.gen_range(-1.5..1.5));
            let t = Vector3::from_fn(|_, _| rng.gen_range(-2000.0..2000.0));
            Device::Frame(r, t)
        }
    };
    let values = measure_at(&truth, q, device, NOISE_MM, rng);
    let meas = match s.method {
        Method::ThreeD => Measurements::three_d(n, q.to_vec(), values),
        Method::OneD => Measurements::one_d(n, q.to_vec(), values),
    };
    let input = Stage2Input {
        robot: s.robot,
        meas: &meas,
        selection: s.sel,
        bounds: &BoundSettings::default(),
        solver: SolverKind::TrustRegion,
        settings: Settings::default(),
        objective: s.objective,
        relax_points_rule: false,
    };
    let res = calibrate(&input, Control::default()).expect("stage 2 runs");
    let limits = default_limits(s.robot);
    let held = random_poses(&limits, HELD_OUT, rng);
    aligned_mse(&res.calibrated, &truth, &held)
}

/// Observed RMS validation error (mm) over `trials`, at the planned poses and at fresh random
/// poses each trial.
fn monte_carlo(s: &Setup<'_>, planned: &[f64], points: usize, trials: usize) -> (f64, f64) {
    let limits = default_limits(s.robot);
    let runs: Vec<(f64, f64)> = (0..trials)
        .into_par_iter()
        .map(|t| {
            let mut rng = ChaCha8Rng::seed_from_u64(1000 + t as u64);
            let p = trial(s, planned, &mut rng);
            let q = random_poses(&limits, points, &mut rng);
            (p, trial(s, &q, &mut rng))
        })
        .collect();
    let mean = |f: fn(&(f64, f64)) -> f64| runs.iter().map(f).sum::<f64>() / trials as f64;
    (mean(|r| r.0).sqrt(), mean(|r| r.1).sqrt())
}

fn planned(
    robot: &Robot,
    sel: &Selection,
    method: Method,
    objective: Objective,
    points: usize,
) -> PlanResult {
    let spec = PlanSpec {
        method,
        objective,
        selection: sel.clone(),
        goal: Goal::Points(points),
        candidates: 2000,
        noise_mm: NOISE_MM,
        seed: 7,
        limits: default_limits(robot),
        workspace: None,
        encoder: None,
        curve: false,
    };
    plan(robot, &spec, Control::default()).unwrap()
}

fn check(name: &str, method: Method, objective: Objective, points: usize, margin: f64) {
    let robot = find_preset("HP20D").unwrap();
    let sel = build_model(&robot, ModelKind::DhMinus, method == Method::ThreeD).selection;
    let plan = planned(&robot, &sel, method, objective, points);
    let s = Setup {
        robot: &robot,
        sel: &sel,
        method,
        objective,
        encoder: plan.encoder,
    };
    let (obs_planned, obs_random) = monte_carlo(&s, &plan.q, points, TRIALS);
    let ratio = obs_planned / obs_random;
    let agree = obs_planned / plan.predicted_rms_mm;
    eprintln!(
        "{name}: {points} poses; predicted planned {:.2} um, random {:.2} um; Monte Carlo planned {:.2} um, random {:.2} um; observed ratio {ratio:.3}; observed/predicted (planned) {agree:.3}, (random) {:.3}",
        plan.predicted_rms_mm * 1e3,
        plan.random_rms_mm * 1e3,
        obs_planned * 1e3,
        obs_random * 1e3,
        obs_random / plan.random_rms_mm
    );
    assert!(
        ratio < margin,
        "{name}: planned/random {ratio:.3} is not below {margin}"
    );
    assert!(
        (agree - 1.0).abs() < 0.2,
        "{name}: Monte Carlo {obs_planned} mm vs predicted {} mm",
        plan.predicted_rms_mm
    );
    let agree_random = obs_random / plan.random_rms_mm;
    assert!(
        (agree_random - 1.0).abs() < 0.2,
        "{name}: Monte Carlo random {obs_random} mm vs predicted {} mm",
        plan.random_rms_mm
    );
}

#[test]
fn planned_3d_poses_beat_random_ones_and_the_prediction_holds() {
    check(
        "3d distances",
        Method::ThreeD,
        Objective::Distances,
        24,
        0.9,
    );
}

#[test]
fn planned_1d_poses_beat_random_ones_and_the_prediction_holds() {
    check("1d", Method::OneD, Objective::Distances, 30, 0.75);
}
