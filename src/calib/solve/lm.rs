//! Levenberg-Marquardt (eq. 3.17) for comparison: `(H + lambda D^2) dx = -g` with Marquardt's
//! diagonal `D^2 = diag H`, lambda divided by 10 after a success and multiplied by 10 after a
//! failure; bounds are handled by the same active set and feasible steps as the trust region.

use super::driver::{self, Method};
use super::step::{Step, feasible_step};
use super::{Bounds, Control, LeastSquares, Linearised, Report, Settings, Termination};
use nalgebra::{Cholesky, DMatrix, DVector};

/// Minimises `problem` from `x0` inside `bounds`.
pub fn minimize<P: LeastSquares + ?Sized>(
    problem: &mut P,
    x0: &[f64],
    bounds: &Bounds,
    settings: &Settings,
    control: Control<'_>,
) -> Report {
    driver::run::<Marquardt, P>(problem, x0, bounds, settings, control)
}

/// Failed steps in a row after which lambda has grown by 1e40 and the solve stops.
const MAX_FAILURES: usize = 40;

/// Levenberg-Marquardt's own state: the damping and the failures since the last success.
pub(crate) struct Marquardt {
    lambda: f64,
    failures: usize,
}

impl Method for Marquardt {
    fn start(_: &Linearised, _: &Bounds, _: &Settings) -> Self {
        Marquardt {
            lambda: 1e-3,
            failures: 0,
        }
    }

    fn propose(&mut self, state: &Linearised, free: &[usize], bounds: &Bounds) -> Option<Step> {
        let lambda = self.lambda;
        let mut damped = |mut h: DMatrix<f64>, g: &DVector<f64>, _: f64| {
            for a in 0..g.len() {
                h[(a, a)] += lambda;
            }
            Cholesky::new(h).map(|c| c.solve(&(-g)))
        };
        feasible_step(state, free, bounds, &mut damped)
    }

    fn accept(&mut self, actual: f64, _: &Step) -> bool {
        let gained = actual > 0.0;
        if !gained {
            return false;
        }
        self.failures = 0;
        self.lambda = (self.lambda / 10.0).max(1e-12);
        true
    }

    fn restrict(
        &mut self,
        rejected: Option<&Step>,
        state: &Linearised,
        settings: &Settings,
    ) -> Option<Termination> {
        self.lambda *= 10.0;
        self.failures += 1;
        let floor = settings.xtol * (settings.xtol + state.scaled_norm(&state.x));
        // A step cut short by the box says nothing about the step length the model wants.
        let tiny = rejected.is_some_and(|s| !s.cut && s.scaled_norm <= floor);
        (self.failures > MAX_FAILURES || tiny).then_some(Termination::StepTolerance)
    }
}
