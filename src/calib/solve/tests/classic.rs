//! The classic problems (MINPACK's set, as levenberg-marquardt's `test_examples.rs` uses them)
//! through `LeastSquares`, for both solvers.

use super::assert_honest;
use crate::calib::solve::{Bounds, Control, LeastSquares, Report, Settings, SolverKind, solve};

/// Residuals and their row-major Jacobian at `x`.
type Eval = fn(&[f64]) -> (Vec<f64>, Vec<f64>);

/// A problem given by its `Eval`.
struct Classic {
    dim: usize,
    residuals: usize,
    eval: Eval,
}

impl LeastSquares for Classic {
    fn dim(&self) -> usize {
        self.dim
    }

    fn residual_count(&self) -> usize {
        self.residuals
    }

    fn cost(&mut self, x: &[f64]) -> f64 {
        0.5 * (self.eval)(x).0.iter().map(|r| r * r).sum::<f64>()
    }

    fn normal(&mut self, x: &[f64], jtj: &mut [f64], jtr: &mut [f64]) -> f64 {
        let (r, j) = (self.eval)(x);
        let n = self.dim;
        for a in 0..n {
            jtr[a] = (0..r.len()).map(|i| j[i * n + a] * r[i]).sum();
            for c in 0..n {
                jtj[a * n + c] = (0..r.len()).map(|i| j[i * n + a] * j[i * n + c]).sum();
            }
        }
        0.5 * r.iter().map(|v| v * v).sum::<f64>()
    }
}

fn rosenbrock() -> Classic {
    Classic {
        dim: 2,
        residuals: 2,
        eval: |x| {
            let r = vec![10.0 * (x[1] - x[0] * x[0]), 1.0 - x[0]];
            (r, vec![-20.0 * x[0], 10.0, -1.0, 0.0])
        },
    }
}

fn powell_singular() -> Classic {
    Classic {
        dim: 4,
        residuals: 4,
        eval: |x| {
            let (s5, s10) = (5f64.sqrt(), 10f64.sqrt());
            let (u, v) = (x[1] - 2.0 * x[2], x[0] - x[3]);
            let r = vec![x[0] + 10.0 * x[1], s5 * (x[2] - x[3]), u * u, s10 * v * v];
            #[rustfmt::skip]
            let j = vec![
                1.0, 10.0, 0.0, 0.0,
                0.0, 0.0, s5, -s5,
                0.0, 2.0 * u, -4.0 * u, 0.0,
                2.0 * s10 * v, 0.0, 0.0, -2.0 * s10 * v,
            ];
            (r, j)
        },
    }
}

/// Two nearly parallel columns, solution `(-1, 3)`: from 0 the Gauss-Newton step leaves the box
/// `|x2| <= 0.5` and clamping it predicts an increase.
fn near_parallel() -> Classic {
    Classic {
        dim: 2,
        residuals: 2,
        eval: |x| {
            let r = vec![x[0] + x[1] - 2.0, x[0] + 1.01 * x[1] - 2.03];
            (r, vec![1.0, 1.0, 1.0, 1.01])
        },
    }
}

fn boxed(lower: &[f64], upper: &[f64]) -> Bounds {
    Bounds {
        lower: lower.to_vec(),
        upper: upper.to_vec(),
    }
}

fn run(problem: &mut Classic, x0: &[f64], bounds: &Bounds) -> Vec<(SolverKind, Report)> {
    [SolverKind::TrustRegion, SolverKind::LevenbergMarquardt]
        .into_iter()
        .map(|kind| {
            let rep = solve(
                kind,
                problem,
                x0,
                bounds,
                &Settings::default(),
                Control::default(),
            );
            println!(
                "{kind:?}: {:?} after {} iterations ({} evaluations), x = {:?}, cost {:e}",
                rep.termination, rep.iterations, rep.evaluations, rep.x, rep.cost
            );
            assert_honest(problem, &rep, bounds);
            (kind, rep)
        })
        .collect()
}

#[test]
fn rosenbrock_is_solved_from_the_standard_start_by_both_solvers() {
    let bounds = boxed(&[-10.0, -10.0], &[10.0, 10.0]);
    for (kind, rep) in run(&mut rosenbrock(), &[-1.2, 1.0], &bounds) {
        assert!(
            rep.termination.converged(),
            "{kind:?}: {:?}",
            rep.termination
        );
        assert!(rep.iterations > 1, "{kind:?}");
        for v in &rep.x {
            assert!((v - 1.0).abs() < 1e-8, "{kind:?}: {:?}", rep.x);
        }
    }
}

#[test]
fn powell_singular_function_goes_to_zero_without_a_false_convergence() {
    // The Jacobian is singular at the solution 0, so convergence is only linear.
    let bounds = boxed(&[-100.0; 4], &[100.0; 4]);
    let mut p = powell_singular();
    for (kind, rep) in run(&mut p, &[3.0, -1.0, 0.0, 1.0], &bounds) {
        assert!(
            rep.cost < 1e-12 * rep.cost_history[0],
            "{kind:?}: {:e}",
            rep.cost
        );
        assert!(
            rep.x.iter().all(|v| v.abs() < 1e-2),
            "{kind:?}: {:?}",
            rep.x
        );
    }
}

#[test]
fn rosenbrock_with_x1_at_most_one_half_ends_on_that_bound() {
    // For x1 <= 1/2 the best x2 is x1^2, leaving 0.5 (1 - x1)^2: the minimum is on the bound,
    // at (1/2, 1/4) with cost 1/8.
    let bounds = boxed(&[-10.0, -10.0], &[0.5, 10.0]);
    for (kind, rep) in run(&mut rosenbrock(), &[-1.2, 1.0], &bounds) {
        assert!(
            rep.termination.converged(),
            "{kind:?}: {:?}",
            rep.termination
        );
        assert_eq!(rep.x[0], 0.5, "{kind:?}");
        assert!((rep.x[1] - 0.25).abs() < 1e-8, "{kind:?}: {:?}", rep.x);
        assert!((rep.cost - 0.125).abs() < 1e-12, "{kind:?}: {}", rep.cost);
    }
}

#[test]
fn a_step_that_leaves_the_box_is_solved_again_with_the_clipped_variable_held() {
    // With x2 held at 1/2 the best x1 is the mean of 1.5 and 1.525, leaving two residuals of
    // +-0.0125.
    let bounds = boxed(&[-10.0, -0.5], &[10.0, 0.5]);
    let mut p = near_parallel();
    let x0 = [0.0, 0.0];
    for (kind, rep) in run(&mut p, &x0, &bounds) {
        assert!(
            rep.termination.converged(),
            "{kind:?}: {:?}",
            rep.termination
        );
        assert_eq!(rep.x[1], 0.5, "{kind:?}");
        assert!((rep.x[0] - 1.5125).abs() < 1e-9, "{kind:?}: {:?}", rep.x);
        assert!(
            (rep.cost - 0.0125f64.powi(2)).abs() < 1e-14,
            "{kind:?}: {}",
            rep.cost
        );
    }
}
