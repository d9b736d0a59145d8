//! Issue 10, item 4: a weak parameter (theta6 with the tool 2.8 mm from the last axis) whose
//! unconstrained step leaves a tight box. Clamping that step predicted an increase, and the
//! solvers used to stop at once reporting `CostTolerance` far from the optimum.

use super::assert_honest;
use crate::calib::kinematics::ParamKind;
use crate::calib::objective::{Measurements, Problem};
use crate::calib::params::{BoundSettings, Method, ModelKind, Scenario, build_model};
use crate::calib::robots::find_preset;
use crate::calib::solve::{Bounds, Control, Settings, lm, tr};
use crate::calib::stage2::{locate_encoder, variable_bounds};
use crate::calib::synth::{SimSpec, simulate};

/// MH6 with its tool `offset` mm from axis 6 in x and y, 60 simulated 1DCAL points with joints
/// within `range_deg` of home (0.02 mm noise), `model`'s selection, theta6 bounded to
/// `theta6_deg` and the rest as repaired. Returns the problem, Stage 2's start and the box.
pub(crate) fn weak_theta6(
    seed: u64,
    model: ModelKind,
    selection_mask: u32,
    overrides: Vec<(ParamKind, f64)>,
    range_deg: f64,
) -> (Problem, Vec<f64>, Bounds) {
    let mut robot = find_preset("MH6").unwrap();
    robot.tool.x = 2.0;
    robot.tool.y = 2.0;
    let mut spec = SimSpec::new(Method::OneD, 60, 0.02, seed);
    spec.joint_range = range_deg.to_radians();
    let sim = simulate(&robot, &spec).unwrap();
    let meas = Measurements::one_d(6, sim.calibration.q, sim.calibration.values);
    let mut sel = build_model(&robot, model, false).selection;
    let keep: Vec<bool> = (0..sel.len())
        .map(|k| selection_mask >> k & 1 == 1)
        .collect();
    let mut k = 0;
    sel.kinds.retain(|_| {
        k += 1;
        keep[k - 1]
    });
    let sel = crate::calib::params::Selection::new(sel.kinds, 6);
    let bs = BoundSettings::new(Scenario::Repaired, 10.0, overrides).unwrap();
    let enc = locate_encoder(&robot, &meas).unwrap();
    let bounds = variable_bounds(&sel, &bs, Some(enc));
    let mut x0 = vec![0.0; sel.len() + 3];
    x0[sel.len()..].copy_from_slice(enc.0.as_slice());
    (
        Problem::new(robot.geometry(), sel.indices.clone(), meas),
        x0,
        bounds,
    )
}

fn rms(p: &Problem, cost: f64) -> f64 {
    (2.0 * cost / p.residual_count() as f64).sqrt()
}

/// Runs both solvers; asserts `first` ends no higher than `second` and that neither claims a
/// convergence it did not reach.
fn check(model: ModelKind, seed: u64, first_is_tr: bool) {
    let t6 = vec![(ParamKind::Theta(5), 0.5)];
    let (mut p, x0, b) = weak_theta6(seed, model, u32::MAX, t6, 10.0);
    let s = Settings::default();
    let t = tr::minimize(&mut p, &x0, &b, &s, Control::default());
    let l = lm::minimize(&mut p, &x0, &b, &s, Control::default());
    println!(
        "{model:?} seed {seed}: start {:.4} mm; TR {:?} after {} iterations at {:.4} mm; LM {:?} after {} at {:.4} mm",
        rms(&p, t.cost_history[0]),
        t.termination,
        t.iterations,
        rms(&p, t.cost),
        l.termination,
        l.iterations,
        rms(&p, l.cost)
    );
    assert_honest(&mut p, &t, &b);
    assert_honest(&mut p, &l, &b);
    let (a, z) = if first_is_tr { (&t, &l) } else { (&l, &t) };
    assert!(
        a.cost <= z.cost * (1.0 + 1e-9) + 1e-12,
        "{:.6} mm against {:.6} mm",
        rms(&p, a.cost),
        rms(&p, z.cost)
    );
}

#[test]
fn trust_region_does_not_report_convergence_at_a_step_clamped_on_a_weak_theta6() {
    check(ModelKind::DhMinus, 3, true);
}

#[test]
fn levenberg_marquardt_does_not_report_convergence_at_a_step_clamped_on_a_weak_theta6() {
    check(ModelKind::DhMinusMinus, 2, false);
}
