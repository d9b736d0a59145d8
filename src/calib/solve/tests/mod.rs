//! Solver tests: the classic problems through `LeastSquares`, the weak bounded parameter of
//! issue 10 on simulated 1DCAL data, and a property over random selections and bounds.

mod classic;
mod props;
mod weak;

use super::{Bounds, LeastSquares, Linearised, Report, Termination};

/// Fails if `rep` claims convergence while its scaled projected gradient is clearly non-zero
/// (1e-4 of `|r|`; the tolerances of a converged solve leave it below about 1e-6). A zero
/// residual is a minimum whatever its gradient.
pub(crate) fn assert_honest<P: LeastSquares>(problem: &mut P, rep: &Report, bounds: &Bounds) {
    let at_end = Linearised::new(problem, &rep.x, bounds);
    let pg = at_end.projected_gradient(bounds);
    let r = (2.0 * rep.cost).sqrt();
    assert!(
        !rep.termination.converged()
            || rep.termination == Termination::ZeroResidual
            || pg <= 1e-4 * r,
        "{:?} after {} iterations at cost {:e}, but the scaled projected gradient is {pg:e} (|r| = {r:e})",
        rep.termination,
        rep.iterations,
        rep.cost
    );
}
