//! End to end on a simulated HP20D: calibrate with DH(-), validate on held-out data, correct targets.

use kincal::calib::correct::{IkSettings, correct_joints};
use kincal::calib::kinematics::{Geometry, ParamKind, rot_x, rot_z, tool_point};
use kincal::calib::metrics::{model_points, validate_3d};
use kincal::calib::objective::{Measurements, Problem};
use kincal::calib::params::{ModelKind, build_model};
use kincal::calib::robots::find_preset;
use kincal::calib::solve::{Bounds, Control, Settings, SolverKind, solve};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};

/// Table 4.1's errors, plus (if `unmodeled`) ones DH(-) cannot represent: twists, a zero d.
fn real_robot(nominal: &Geometry, unmodeled: bool) -> Geometry {
    let mut g = kincal::calib::synth::reference_truth(&find_preset("HP20D").unwrap()).unwrap();
    assert_eq!(g.joints, nominal.joints);
    let deg = |v: f64| v.to_radians();
    if unmodeled {
        for (k, d) in [
            (ParamKind::Alpha(1), deg(0.03)),
            (ParamKind::Alpha(2), deg(-0.02)),
            (ParamKind::Alpha(4), deg(0.04)),
            (ParamKind::D(1), 0.3),
        ] {
            g.values[k.index(6)] += d;
        }
    }
    g
}

/// DH(-) (with tool) identified by 3DCAL from 60 noise-free points of `real`.
fn calibrate(nominal: &Geometry, real: &Geometry) -> Geometry {
    let robot = find_preset("HP20D").unwrap();
    let q_cal = configurations(60, 1);
    let xyz: Vec<f64> = model_points(real, &q_cal)
        .iter()
        .flat_map(|p| [p.x, p.y, p.z])
        .collect();
    let sel = build_model(&robot, ModelKind::DhMinus, true)
        .selection
        .indices;
    let m = sel.len();
    let mut problem = Problem::new(nominal.clone(), sel, Measurements::three_d(6, q_cal, xyz));
    let bounds = Bounds {
        lower: vec![-5.0; m],
        upper: vec![5.0; m],
    };
    let x0 = vec![0.0; m];
    let (s, c) = (Settings::default(), Control::default());
    let report = solve(SolverKind::TrustRegion, &mut problem, &x0, &bounds, &s, c);
    problem.geometry_at(&report.x)
}

fn configurations(count: usize, seed: u64) -> Vec<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let ranges = [
        (-1.2, 1.2),
        (-0.5, 0.8),
        (-0.8, 0.8),
        (-2.0, 2.0),
        (0.3, 1.4),
        (-3.0, 3.0),
    ];
    (0..count)
        .flat_map(|_| ranges.map(|(lo, hi)| rng.gen_range(lo..hi)).to_vec())
        .collect()
}

#[test]
fn dh_minus_calibration_cuts_the_held_out_position_error_tenfold() {
    let nominal = find_preset("HP20D").unwrap().geometry();
    let real = real_robot(&nominal, true);
    let calibrated = calibrate(&nominal, &real);

    let q_val = configurations(30, 2);
    let frame = rot_z(0.8) * rot_x(-0.2);
    let measured: Vec<Vector3<f64>> = model_points(&real, &q_val)
        .iter()
        .map(|p| frame * p + Vector3::new(1800.0, -600.0, 250.0))
        .collect();
    let v = validate_3d(&nominal, &calibrated, &q_val, &measured, &[], None).unwrap();
    let (before, after) = (v.nominal.stats.mean, v.calibrated.stats.mean);
    assert!(after <= 0.1 * before, "mean error {before} -> {after} mm");
    assert!(v.calibrated.stats.max <= 0.1 * v.nominal.stats.max);
    assert!(v.improvement.mean.unwrap() >= 90.0);
}

#[test]
fn targets_corrected_with_an_identified_model_bring_the_real_robot_within_0_05_mm() {
    let nominal = find_preset("HP20D").unwrap().geometry();
    let real = real_robot(&nominal, false);
    let calibrated = calibrate(&nominal, &real);
    for q_t in configurations(10, 3).chunks(6) {
        let q_deg: Vec<f64> = q_t.iter().map(|v| v.to_degrees()).collect();
        let c = correct_joints(&nominal, &calibrated, &q_deg, &IkSettings::default()).unwrap();
        let q_cmd: Vec<f64> = c.q_deg.iter().map(|v| v.to_radians()).collect();
        let target = tool_point(&nominal, q_t);
        let miss = (tool_point(&real, &q_cmd) - target).norm();
        let uncorrected = (tool_point(&real, q_t) - target).norm();
        assert!(c.converged && miss < 0.05, "miss {miss} mm");
        assert!(uncorrected > 1.0, "uncorrected miss {uncorrected} mm");
    }
}
