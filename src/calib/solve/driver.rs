//! The skeleton both Stage 2 methods run. Before each step: cancellation, a non-finite cost, a
//! zero residual, the iteration limit and the free set. Then the method proposes a feasible
//! step (`step`); a step the model does not expect to gain from, or one the objective rejects,
//! makes the method restrict itself (smaller radius, larger lambda). After an accepted step:
//! relinearise, record the cost, count the iteration and test convergence.
//!
//! Cost and step tolerances only end a solve when the model itself has nothing left to gain
//! (`model_gain <= ftol * cost`): a step made short or useless by the box, or by a small radius,
//! says nothing about the point being optimal.

use super::step::{Step, model_gain};
use super::{Bounds, Control, LeastSquares, Linearised, Report, Settings, Termination};

/// How a method proposes steps and adapts their size; the skeleton does the rest.
pub(crate) trait Method: Sized {
    /// The method's initial state at the starting point.
    fn start(state: &Linearised, bounds: &Bounds, settings: &Settings) -> Self;
    /// A feasible step over `free`, or `None` when the method must restrict itself first.
    fn propose(&mut self, state: &Linearised, free: &[usize], bounds: &Bounds) -> Option<Step>;
    /// Whether a trial that lowered the cost by `actual` is accepted (and the step may grow).
    fn accept(&mut self, actual: f64, step: &Step) -> bool;
    /// Restricts the next step after `rejected` (or after no usable step, `None`); `Some` ends
    /// the solve.
    fn restrict(
        &mut self,
        rejected: Option<&Step>,
        state: &Linearised,
        settings: &Settings,
    ) -> Option<Termination>;
}

/// Minimises `problem` from `x0` inside `bounds` with method `M`.
pub(crate) fn run<M: Method, P: LeastSquares + ?Sized>(
    problem: &mut P,
    x0: &[f64],
    bounds: &Bounds,
    settings: &Settings,
    control: Control<'_>,
) -> Report {
    let mut state = Linearised::new(problem, x0, bounds);
    let mut method = M::start(&state, bounds, settings);
    let residuals = problem.residual_count();
    let mut evaluations = 1;
    let mut history = vec![state.cost];
    let mut iterations = 0;
    let (mut scratch_h, mut scratch_g) = (vec![0.0; state.dim * state.dim], vec![0.0; state.dim]);
    let termination = loop {
        if let Some(t) = before_step(&state, iterations, residuals, settings, control) {
            break t;
        }
        let free = state.free(bounds);
        if free.is_empty() || state.projected_gradient(bounds) == 0.0 {
            break Termination::GradientTolerance;
        }
        let step = method.propose(&state, &free, bounds);
        // A step that promises (next to) nothing ends the solve only if the model agrees that
        // nothing is left anywhere in the box; otherwise the step was too restricted.
        let promising = step
            .as_ref()
            .is_some_and(|s| s.pred > settings.ftol * state.cost * 1e-3);
        if !promising && nothing_to_gain(&state, &free, bounds, settings) {
            break Termination::CostTolerance;
        }
        let Some(step) = step.filter(|s| s.pred > 0.0) else {
            // The model is trusted too far (or cannot be solved) here: restrict, do not stop.
            match method.restrict(None, &state, settings) {
                Some(t) => break t,
                None => continue,
            }
        };
        // With `linearise_trials` the normal equations are built at the trial point at once:
        // steps are nearly always accepted, and the problem keeps this result, so accepting
        // costs no second pass over the data.
        let trial_cost = if settings.linearise_trials {
            problem.normal(&step.xt, &mut scratch_h, &mut scratch_g)
        } else {
            problem.cost(&step.xt)
        };
        evaluations += 1;
        if !trial_cost.is_finite() || !method.accept(state.cost - trial_cost, &step) {
            match method.restrict(Some(&step), &state, settings) {
                Some(t) => break t,
                None => continue,
            }
        }
        let prev = state.cost;
        state.x = step.xt.clone();
        state.relinearise(problem);
        evaluations += 1;
        iterations += 1;
        history.push(state.cost);
        if let Some(t) = converged_after_step(&state, prev, &step.dx, bounds, residuals, settings) {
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

/// The checks before a step: cancelled, non-finite, zero residual, iteration limit.
fn before_step(
    state: &Linearised,
    iterations: usize,
    residuals: usize,
    settings: &Settings,
    control: Control<'_>,
) -> Option<Termination> {
    if control.cancelled() {
        return Some(Termination::Cancelled);
    }
    if !state.cost.is_finite() {
        return Some(Termination::NonFinite);
    }
    if zero_residual(state, residuals) {
        return Some(Termination::ZeroResidual);
    }
    (iterations >= settings.max_iterations).then_some(Termination::MaxIterations)
}

fn zero_residual(state: &Linearised, residuals: usize) -> bool {
    (2.0 * state.cost / residuals.max(1) as f64).sqrt() < 1e-11
}

/// Whether the model cannot gain more than `ftol` of the cost anywhere the step can go.
fn nothing_to_gain(
    state: &Linearised,
    free: &[usize],
    bounds: &Bounds,
    settings: &Settings,
) -> bool {
    free.is_empty() || model_gain(state, free, bounds) <= settings.ftol * state.cost
}

/// The convergence test after an accepted step.
fn converged_after_step(
    state: &Linearised,
    prev_cost: f64,
    dx: &[f64],
    bounds: &Bounds,
    residuals: usize,
    settings: &Settings,
) -> Option<Termination> {
    if !state.cost.is_finite() {
        return Some(Termination::NonFinite);
    }
    if zero_residual(state, residuals) {
        return Some(Termination::ZeroResidual);
    }
    // Small changes count only where the model agrees there is nothing left.
    let small_change = (prev_cost - state.cost).abs() <= settings.ftol * prev_cost;
    let xn = state.scaled_norm(&state.x);
    let small_step = state.scaled_norm(dx) <= settings.xtol * (settings.xtol + xn);
    if (small_change || small_step) && nothing_to_gain(state, &state.free(bounds), bounds, settings)
    {
        return Some(if small_change {
            Termination::CostTolerance
        } else {
            Termination::StepTolerance
        });
    }
    if state.projected_gradient(bounds) <= settings.gtol * (2.0 * state.cost).sqrt().max(1e-300) {
        return Some(Termination::GradientTolerance);
    }
    None
}
