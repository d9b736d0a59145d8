//! Stage 2 on simulated data: exact recovery without noise, honest standard errors with noise,
//! and the agreement of the trust region with Levenberg-Marquardt.

mod common;

use common::*;
use kincal::calib::objective::{MeasuredValues, Measurements};
use kincal::calib::params::Method;
use kincal::calib::solve::SolverKind;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

fn user(angle: bool, v: f64) -> f64 {
    if angle { v.to_degrees() } else { v }
}

#[test]
fn noise_free_data_gives_back_the_tables_errors_to_1e_6_with_both_solvers() {
    for (name, method, _) in CASES {
        let r = robot(name);
        let s = sim(&r, method, points_of(name), 0.0, 7);
        let meas = measurements(&r, &s, method);
        let sel = dh_minus(&r);
        let truth = true_deltas(&s, &sel);
        for solver in [SolverKind::TrustRegion, SolverKind::LevenbergMarquardt] {
            let res = solve(&r, &meas, &sel, solver);
            assert!(
                res.report.termination.converged(),
                "{name} {solver:?}: {:?}",
                res.report.termination
            );
            for (e, t) in res.estimates.iter().zip(&truth) {
                let err = user(e.kind.is_angle(), e.delta - t).abs();
                assert!(
                    err < 1e-6,
                    "{name} {solver:?} {}: off by {err}",
                    e.kind.name()
                );
            }
            assert!(res.rms_after < 1e-8, "{name}: rms {}", res.rms_after);
            if let (Some((enc, _, _)), Some(true_enc)) = (res.encoder, s.encoder) {
                assert!(
                    (enc - true_enc).norm() < 1e-6,
                    "{name} encoder {enc} vs {true_enc}"
                );
            }
        }
    }
}

#[test]
fn trust_region_and_levenberg_marquardt_reach_the_same_solution() {
    let r = robot("HP20D");
    let s = sim(&r, Method::ThreeD, 87, 0.02, 3);
    let meas = measurements(&r, &s, Method::ThreeD);
    let sel = dh_minus(&r);
    let tr = solve(&r, &meas, &sel, SolverKind::TrustRegion);
    let lm = solve(&r, &meas, &sel, SolverKind::LevenbergMarquardt);
    for (a, b) in tr.estimates.iter().zip(&lm.estimates) {
        assert!(
            (a.delta - b.delta).abs() < 1e-7,
            "{}: {} vs {}",
            a.kind.name(),
            a.delta,
            b.delta
        );
    }
    println!(
        "HP20D DH(-), 87 points: TR {} iterations ({} evaluations), LM {} iterations ({} evaluations)",
        tr.report.iterations, tr.report.evaluations, lm.report.iterations, lm.report.evaluations
    );
}

/// Adds fresh noise to noise-free measurements.
fn noisy(clean: &Measurements, sigma: f64, rng: &mut ChaCha8Rng) -> Measurements {
    let n = Normal::new(0.0, sigma).unwrap();
    let mut out = clean.clone();
    match &mut out.values {
        MeasuredValues::Points(p) => p.iter_mut().for_each(|v| {
            for k in 0..3 {
                v[k] += n.sample(rng);
            }
        }),
        MeasuredValues::Radii(r) => r.iter_mut().for_each(|v| *v += n.sample(rng)),
    }
    out
}

#[test]
fn standard_errors_match_the_spread_over_200_noisy_repetitions() {
    for (name, method, sigma) in CASES {
        let r = robot(name);
        let s = sim(&r, method, points_of(name), 0.0, 11);
        let clean = measurements(&r, &s, method);
        let sel = dh_minus(&r);
        let truth = true_deltas(&s, &sel);
        let mut rng = ChaCha8Rng::seed_from_u64(2024);
        let reps = 200;
        let mut deltas = vec![Vec::with_capacity(reps); sel.len()];
        let mut reported = vec![0.0; sel.len()];
        let mut outside = 0;
        for _ in 0..reps {
            let meas = noisy(&clean, sigma, &mut rng);
            let res = solve(&r, &meas, &sel, SolverKind::TrustRegion);
            for (k, e) in res.estimates.iter().enumerate() {
                deltas[k].push(e.delta);
                reported[k] += e.std_error / reps as f64;
                if (e.delta - truth[k]).abs() > 3.0 * e.std_error {
                    outside += 1;
                }
            }
        }
        // With 3-sigma intervals about 0.27 % of estimates fall outside; allow 1.5 %.
        let total = reps * sel.len();
        assert!(
            outside * 1000 <= total * 15,
            "{name}: {outside} of {total} outside 3 std errors"
        );
        for k in 0..sel.len() {
            let mean = deltas[k].iter().sum::<f64>() / reps as f64;
            let sd = (deltas[k]
                .iter()
                .map(|d| (d - mean) * (d - mean))
                .sum::<f64>()
                / (reps - 1) as f64)
                .sqrt();
            let ratio = reported[k] / sd;
            assert!(
                (0.75..=1.25).contains(&ratio),
                "{name} {}: reported {:.3e} vs spread {:.3e} (ratio {ratio:.3})",
                sel.kinds[k].name(),
                reported[k],
                sd
            );
        }
    }
}

#[test]
fn a_parameter_held_by_a_tight_bound_is_reported_at_the_bound() {
    use kincal::calib::kinematics::ParamKind;
    use kincal::calib::params::{BoundSettings, Scenario};
    use kincal::calib::solve::{Control, Settings};
    use kincal::calib::stage2::{Stage2Input, calibrate};
    let r = robot("HP20D");
    let s = sim(&r, Method::ThreeD, 87, 0.0, 5);
    let meas = measurements(&r, &s, Method::ThreeD);
    let sel = dh_minus(&r);
    // theta3's true error is 1.001 deg: a 0.5 deg bound must hold it there.
    let bounds =
        BoundSettings::new(Scenario::Repaired, 10.0, vec![(ParamKind::Theta(2), 0.5)]).unwrap();
    let input = Stage2Input {
        robot: &r,
        meas: &meas,
        selection: &sel,
        bounds: &bounds,
        solver: SolverKind::TrustRegion,
        settings: Settings::default(),
        objective: kincal::calib::objective::Objective::Distances,
        relax_points_rule: false,
    };
    let res = calibrate(&input, Control::default()).unwrap();
    let t3 = res
        .estimates
        .iter()
        .find(|e| e.kind == ParamKind::Theta(2))
        .unwrap();
    assert!(
        t3.at_bound && (t3.delta.to_degrees() - 0.5).abs() < 1e-9,
        "{t3:?}"
    );
    // Others may be pushed to their bounds while compensating; each flag must be true to fact.
    for e in &res.estimates {
        let w = bounds.half_width(e.kind);
        assert_eq!(
            e.at_bound,
            (e.delta.abs() - w).abs() < 1e-9 * w,
            "{}",
            e.kind.name()
        );
    }
}

#[test]
fn repeated_configurations_count_once() {
    use kincal::calib::params::BoundSettings;
    use kincal::calib::solve::{Control, Settings};
    use kincal::calib::stage2::{Stage2Input, calibrate};
    let r = robot("HP20D");
    let s = sim(&r, Method::ThreeD, 3, 0.0, 6);
    // 30 rows, but only three distinct configurations.
    let q: Vec<f64> = (0..10).flat_map(|_| s.calibration.q.clone()).collect();
    let xyz: Vec<f64> = (0..10).flat_map(|_| s.calibration.values.clone()).collect();
    let meas = Measurements::three_d(6, q, xyz);
    let sel = kincal::calib::params::parse_selection(&["a2", "theta2", "theta3", "d4"], 6).unwrap();
    let bounds = BoundSettings::default();
    let input = Stage2Input {
        robot: &r,
        meas: &meas,
        selection: &sel,
        bounds: &bounds,
        solver: SolverKind::TrustRegion,
        settings: Settings::default(),
        objective: kincal::calib::objective::Objective::Distances,
        relax_points_rule: false,
    };
    let err = calibrate(&input, Control::default())
        .unwrap_err()
        .to_string();
    // Repeated readings are one pose each: three poses are too few for four unknowns.
    assert!(
        err.contains("too few points") && err.contains("3 distinct configurations"),
        "{err}"
    );
}
