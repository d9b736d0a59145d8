//! Pose-dependent joint errors on simulated data: compliance (gravity torques of the lumped
//! masses) and transmission harmonics are recovered with honest standard errors, and the
//! calibrated model predicts held-out poses at the noise level, where the best geometric fit
//! of the same data cannot.

mod common;

use common::*;
use kincal::calib::kinematics::{ParamKind, tool_point};
use kincal::calib::objective::{Measurements, Objective};
use kincal::calib::params::Method;
use kincal::calib::params::Selection;
use kincal::calib::rigid::fit_rigid;
use kincal::calib::solve::SolverKind;
use kincal::calib::stage2::Stage2Result;
use kincal::calib::synth::{SimSpec, simulate};
use nalgebra::Vector3;

const NOISE_MM: f64 = 0.02;

/// The true pose-dependent terms, in user units (deg/kNm, degrees).
const TERMS: [(&str, f64); 8] = [
    ("c2", 0.6),
    ("c3", 0.9),
    ("h1_s1", 0.004),
    ("h2_c1", -0.005),
    ("h2_s2", 0.003),
    ("h3_s1", 0.006),
    ("h3_c2", -0.004),
    ("h5_s1", 0.008),
];

fn fit(robot: &kincal::calib::robots::Robot, meas: &Measurements, sel: &Selection) -> Stage2Result {
    solve_by(
        robot,
        meas,
        sel,
        SolverKind::TrustRegion,
        Objective::Positions,
    )
}

/// RMS distance of the held-out points from the model's prediction, the device frame fitted.
fn held_out_rms(result: &Stage2Result, q: &[f64], measured: &[f64]) -> f64 {
    let pred: Vec<Vector3<f64>> = q
        .chunks(6)
        .map(|x| tool_point(&result.calibrated, x))
        .collect();
    let m: Vec<Vector3<f64>> = measured
        .chunks(3)
        .map(|c| Vector3::new(c[0], c[1], c[2]))
        .collect();
    let t = fit_rigid(&pred, &m).unwrap();
    let ss: f64 = pred
        .iter()
        .zip(&m)
        .map(|(p, v)| (t.apply(p) - v).norm_squared())
        .sum();
    (ss / m.len() as f64).sqrt()
}

#[test]
fn compliance_and_harmonics_are_recovered_within_three_standard_errors() {
    let r = robot("HP20D");
    let base = dh_minus(&r);
    let terms: Vec<(ParamKind, f64)> = TERMS
        .iter()
        .map(|(name, v)| {
            let k = ParamKind::parse(name, 6).unwrap();
            (k, k.from_user(*v))
        })
        .collect();
    // The dissertation's DH errors, and the pose-dependent terms on top.
    let reference = simulate(&r, &SimSpec::new(Method::ThreeD, 3, 0.0, 1))
        .unwrap()
        .errors;
    let mut spec = SimSpec::new(Method::ThreeD, 300, NOISE_MM, 5);
    spec.errors = Some(
        reference
            .iter()
            .copied()
            .chain(terms.iter().copied())
            .collect(),
    );
    spec.validation_points = 200;
    let s = simulate(&r, &spec).unwrap();
    let meas = measurements(&r, &s, Method::ThreeD);
    let kinds: Vec<ParamKind> = base
        .kinds
        .iter()
        .copied()
        .chain(terms.iter().map(|t| t.0))
        .collect();
    let sel = Selection::new(kinds, 6);
    let whole = fit(&r, &meas, &sel);
    for e in &whole.estimates {
        let truth = s
            .errors
            .iter()
            .filter(|(k, _)| *k == e.kind)
            .map(|(_, d)| d)
            .sum::<f64>();
        let z = (e.delta - truth) / e.std_error;
        assert!(
            z.abs() < 3.0,
            "{}: estimate {} against truth {} {} is {z:.2} standard errors off",
            e.kind.name(),
            e.kind.to_user(e.delta),
            e.kind.to_user(truth),
            e.kind.unit()
        );
    }
    let geometric = fit(&r, &meas, &base);
    let (v_q, v_m) = (&s.validation.q, &s.validation.values);
    let (with, without) = (
        held_out_rms(&whole, v_q, v_m),
        held_out_rms(&geometric, v_q, v_m),
    );
    // Three axes of noise: a perfect model leaves sqrt(3) sigma per point.
    let floor = NOISE_MM * 3f64.sqrt();
    eprintln!(
        "held-out RMS: whole model {with:.4} mm, geometry only {without:.4} mm, noise floor {floor:.4} mm"
    );
    assert!(
        with < 1.1 * floor,
        "the whole model leaves {with} mm, over the noise floor {floor}"
    );
    assert!(
        without > 2.0 * floor,
        "the terms must matter here: geometry alone leaves {without}"
    );
}

/// Over a narrow joint range `cos(q)` barely changes: a joint's first cosine harmonic then
/// moves the point almost as its offset does, and the rank analysis says so.
#[test]
fn the_rank_analysis_names_a_harmonic_that_correlates_with_its_offset() {
    let r = robot("HP20D");
    let mut spec = SimSpec::new(Method::ThreeD, 60, 0.0, 9);
    spec.joint_range = 15f64.to_radians();
    let s = simulate(&r, &spec).unwrap();
    let meas = measurements(&r, &s, Method::ThreeD);
    let names = ["a2", "theta2", "theta3", "h3_c1", "h3_s1"];
    let sel = kincal::calib::params::parse_selection(&names, 6).unwrap();
    let mut p = kincal::calib::objective::Problem::new(r.geometry(), sel.indices.clone(), meas)
        .with_objective(Objective::Positions);
    let x0 = vec![0.0; p.dim()];
    let id = kincal::calib::stage2::identifiability(&mut p, &x0, &sel.kinds);
    let named: Vec<(String, String, f64)> = id
        .correlated
        .iter()
        .filter(|(a, b, _)| *a < sel.len() && *b < sel.len())
        .map(|&(a, b, rho)| (sel.kinds[a].name(), sel.kinds[b].name(), rho))
        .collect();
    assert!(
        named
            .iter()
            .any(|(a, b, rho)| a == "theta3" && b == "h3_c1" && rho.abs() >= 0.9),
        "{named:?}"
    );
    // A wide range tells them apart.
    spec.joint_range = 75f64.to_radians();
    let s = simulate(&r, &spec).unwrap();
    let mut p = kincal::calib::objective::Problem::new(
        r.geometry(),
        sel.indices.clone(),
        measurements(&r, &s, Method::ThreeD),
    )
    .with_objective(Objective::Positions);
    let id = kincal::calib::stage2::identifiability(&mut p, &x0, &sel.kinds);
    assert!(
        !id.correlated
            .iter()
            .any(|&(a, b, _)| (sel.kinds.get(a), sel.kinds.get(b))
                == (Some(&sel.kinds[2]), Some(&sel.kinds[3]))),
        "{:?}",
        id.correlated
    );
}
