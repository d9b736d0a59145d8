//! Bounded trust region (§3.4): the step minimises the quadratic model (3.18) inside the scaled
//! region `|D s| <= delta_k`; the ratio of actual to predicted reduction decides acceptance
//! (`eta1`) and the radius update (`gamma1` shrinks below `eta1`, `gamma2` grows above `eta2`).

use super::{
    Bounds, Control, Linearised, Report, Settings, Termination, converged_after_step,
    trust_region_step,
};
use crate::calib::objective::Problem;

/// Minimises `problem` from `x0` inside `bounds`.
pub fn minimize(
    problem: &mut Problem,
    x0: &[f64],
    bounds: &Bounds,
    settings: &Settings,
    control: Control<'_>,
) -> Report {
    let mut state = Linearised::new(problem, x0, bounds);
    let mut evaluations = 1;
    let mut history = vec![state.cost];
    let width: Vec<f64> = (0..state.dim)
        .map(|k| bounds.upper[k] - bounds.lower[k])
        .collect();
    // Start with the region spanning half of the box Omega in scaled units.
    let mut radius = (0.5 * state.scaled_norm(&width)).max(1e-8);
    let mut iterations = 0;
    let (mut scratch_h, mut scratch_g) = (vec![0.0; state.dim * state.dim], vec![0.0; state.dim]);
    let termination = loop {
        if control.cancelled() {
            break Termination::Cancelled;
        }
        if !state.cost.is_finite() {
            break Termination::NonFinite;
        }
        if (2.0 * state.cost / problem.residual_count().max(1) as f64).sqrt() < 1e-11 {
            break Termination::ZeroResidual;
        }
        if iterations >= settings.max_iterations {
            break Termination::MaxIterations;
        }
        let free = state.free(bounds);
        if free.is_empty() || state.projected_gradient(bounds) == 0.0 {
            break Termination::GradientTolerance;
        }
        let (hs, gs) = state.scaled_free(&free);
        let s = trust_region_step(hs, &gs, radius);
        let step: Vec<f64> = free
            .iter()
            .enumerate()
            .map(|(a, &k)| s[a] / state.scale[k])
            .collect();
        let (xt, dx) = state.trial(&free, &step, bounds);
        let pred = state.predicted(&dx);
        if pred.is_nan() || pred <= 0.0 || pred <= settings.ftol * state.cost * 1e-3 {
            // Nothing left that the model can gain.
            break Termination::CostTolerance;
        }
        // Linearise at the trial point straight away: steps are nearly always accepted, and
        // the problem keeps this result, so accepting costs no second pass over the data.
        let trial_cost = if settings.linearise_trials {
            problem.normal(&xt, &mut scratch_h, &mut scratch_g)
        } else {
            problem.cost(&xt)
        };
        evaluations += 1;
        let rho = (state.cost - trial_cost) / pred;
        let step_norm = state.scaled_norm(&dx);
        if rho.is_nan() || rho < settings.eta1 || !trial_cost.is_finite() {
            radius = settings.gamma1 * radius.min(step_norm);
            if radius <= settings.xtol * (settings.xtol + state.scaled_norm(&state.x)) {
                break Termination::StepTolerance;
            }
            continue;
        }
        if rho > settings.eta2 {
            radius = (settings.gamma2 * radius).max(radius);
        }
        let prev = state.cost;
        state.x = xt;
        state.relinearise(problem);
        evaluations += 1;
        iterations += 1;
        history.push(state.cost);
        if let Some(t) = converged_after_step(
            &state,
            prev,
            &dx,
            bounds,
            problem.residual_count(),
            settings,
        ) {
            break t;
        }
    };
    Report {
        x: state.x,
        cost: state.cost,
        iterations,
        evaluations,
        termination,
        cost_history: history,
    }
}
