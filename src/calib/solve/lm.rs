//! Levenberg-Marquardt (eq. 3.17) for comparison: `(H + lambda D^2) dx = -g` with Marquardt's
//! diagonal `D^2 = diag H`, lambda divided by 10 after a success and multiplied by 10 after a
//! failure; bounds are handled by the same active set and projection as the trust region.

use super::{Bounds, Control, Linearised, Report, Settings, Termination, converged_after_step};
use crate::calib::objective::Problem;
use nalgebra::Cholesky;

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
    let mut lambda = 1e-3;
    let mut iterations = 0;
    let mut failures = 0;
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
        let (mut hs, gs) = state.scaled_free(&free);
        for a in 0..free.len() {
            hs[(a, a)] += lambda;
        }
        let Some(chol) = Cholesky::new(hs) else {
            lambda *= 10.0;
            failures += 1;
            if failures > 40 {
                break Termination::StepTolerance;
            }
            continue;
        };
        let s = chol.solve(&(-gs));
        let step: Vec<f64> = free
            .iter()
            .enumerate()
            .map(|(a, &k)| s[a] / state.scale[k])
            .collect();
        let (xt, dx) = state.trial(&free, &step, bounds);
        let pred = state.predicted(&dx);
        if pred.is_nan() || pred <= 0.0 || pred <= settings.ftol * state.cost * 1e-3 {
            break Termination::CostTolerance;
        }
        let trial_cost = problem.cost(&xt);
        evaluations += 1;
        if trial_cost.is_nan() || trial_cost >= state.cost {
            lambda *= 10.0;
            failures += 1;
            if failures > 40
                || state.scaled_norm(&dx)
                    <= settings.xtol * (settings.xtol + state.scaled_norm(&state.x))
            {
                break Termination::StepTolerance;
            }
            continue;
        }
        failures = 0;
        lambda = (lambda / 10.0).max(1e-12);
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
