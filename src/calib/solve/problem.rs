//! The calibration objective (eqs. 3.9 and 3.11) as a `LeastSquares` problem: each method
//! delegates to `Problem`'s own, so the solvers see exactly what Stage 1 and Stage 2 compute.

use super::LeastSquares;
use crate::calib::objective::Problem;

impl LeastSquares for Problem {
    fn dim(&self) -> usize {
        Problem::dim(self)
    }

    fn residual_count(&self) -> usize {
        Problem::residual_count(self)
    }

    fn cost(&mut self, x: &[f64]) -> f64 {
        Problem::cost(self, x)
    }

    fn normal(&mut self, x: &[f64], jtj: &mut [f64], jtr: &mut [f64]) -> f64 {
        Problem::normal(self, x, jtj, jtr)
    }
}
