//! Bounded trust region (§3.4): the step minimises the quadratic model (3.18) inside the scaled
//! region `|D s| <= delta_k`; the ratio of actual to predicted reduction decides acceptance
//! (`eta1`) and the radius update (`gamma1` shrinks below `eta1`, `gamma2` grows above `eta2`).
//! A step that would leave the box is re-solved with the clipped variables held at their bounds
//! (`step`); when no feasible step promises a decrease the radius shrinks.

use super::driver::{self, Method};
use super::step::{Step, feasible_step, trust_region_step};
use super::{Bounds, Control, LeastSquares, Linearised, Report, Settings, Termination};
use nalgebra::DVector;

/// Minimises `problem` from `x0` inside `bounds`.
pub fn minimize<P: LeastSquares + ?Sized>(
    problem: &mut P,
    x0: &[f64],
    bounds: &Bounds,
    settings: &Settings,
    control: Control<'_>,
) -> Report {
    driver::run::<TrustRegion, P>(problem, x0, bounds, settings, control)
}

/// The trust region's own state: the scaled radius and the constants of §3.4.
pub(crate) struct TrustRegion {
    radius: f64,
    settings: Settings,
}

impl Method for TrustRegion {
    fn start(state: &Linearised, bounds: &Bounds, settings: &Settings) -> Self {
        let width: Vec<f64> = (0..state.dim)
            .map(|k| bounds.upper[k] - bounds.lower[k])
            .collect();
        // Start with the region spanning half of the box Omega in scaled units.
        TrustRegion {
            radius: (0.5 * state.scaled_norm(&width)).max(1e-8),
            settings: settings.clone(),
        }
    }

    fn propose(&mut self, state: &Linearised, free: &[usize], bounds: &Bounds) -> Option<Step> {
        let radius = self.radius;
        let mut subproblem = |h, g: &DVector<f64>, used: f64| {
            let left = (radius * radius - used).max(0.0).sqrt();
            Some(if left > 0.0 {
                trust_region_step(h, g, left)
            } else {
                DVector::zeros(g.len())
            })
        };
        feasible_step(state, free, bounds, &mut subproblem)
    }

    fn accept(&mut self, actual: f64, step: &Step) -> bool {
        let rho = actual / step.pred;
        let good = rho >= self.settings.eta1;
        if !good {
            return false;
        }
        if rho > self.settings.eta2 {
            self.radius = (self.settings.gamma2 * self.radius).max(self.radius);
        }
        true
    }

    fn restrict(
        &mut self,
        rejected: Option<&Step>,
        state: &Linearised,
        settings: &Settings,
    ) -> Option<Termination> {
        // A full step that failed bounds the next one; a step cut by the box does not.
        let reach = match rejected {
            Some(s) if !s.cut => self.radius.min(s.scaled_norm),
            _ => self.radius,
        };
        self.radius = settings.gamma1 * reach;
        let floor = settings.xtol * (settings.xtol + state.scaled_norm(&state.x));
        (self.radius <= floor).then_some(Termination::StepTolerance)
    }
}
