//! Stage 2 solvers for the bounded least-squares problems of eqs. (3.10) and (3.13).
//!
//! Both work on the normal equations `H = J^T J`, `g = J^T r` that `Problem::normal` accumulates,
//! with Moré's column scaling `D = sqrt(diag H)` (kept at its running maximum) so millimetres and
//! radians are comparable, and an active set for the box Omega: a variable on a bound whose
//! gradient points outward is held there, and every trial point is projected onto the box.
//! Not converging is an outcome (`Termination`), never an error.

pub mod anneal;
pub mod lm;
pub mod tr;

use super::objective::Problem;
use nalgebra::{DMatrix, DVector, SymmetricEigen};
use std::sync::atomic::{AtomicBool, Ordering};

/// Which Stage 2 method to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverKind {
    TrustRegion,
    LevenbergMarquardt,
}

impl SolverKind {
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "tr" | "trust-region" => Some(SolverKind::TrustRegion),
            "lm" | "levenberg-marquardt" => Some(SolverKind::LevenbergMarquardt),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            SolverKind::TrustRegion => "tr",
            SolverKind::LevenbergMarquardt => "lm",
        }
    }
}

/// Tolerances and the trust-region constants of §3.4.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    pub max_iterations: usize,
    /// Stop when the (predicted or actual) relative cost decrease falls below this.
    pub ftol: f64,
    /// Stop when the scaled step is this small relative to the scaled point.
    pub xtol: f64,
    /// Stop when the scaled projected gradient is this small relative to the cost.
    pub gtol: f64,
    pub eta1: f64,
    pub eta2: f64,
    pub gamma1: f64,
    pub gamma2: f64,
    /// Build the normal equations at each trial point at once (saves a pass when steps are
    /// mostly accepted, as in Stage 2; Stage 1's far starts reject more, so it turns this off).
    pub linearise_trials: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            max_iterations: 200,
            ftol: 1e-12,
            xtol: 1e-12,
            gtol: 1e-12,
            eta1: 0.25,
            eta2: 0.75,
            gamma1: 0.5,
            gamma2: 2.0,
            linearise_trials: true,
        }
    }
}

impl Settings {
    /// Validated constructor for the trust-region constants (`0 < eta1 < 0.5 < eta2 <= 1`,
    /// `0 < gamma1 < 1 < gamma2`).
    pub fn with_constants(eta1: f64, eta2: f64, gamma1: f64, gamma2: f64) -> Result<Self, String> {
        if !(0.0 < eta1 && eta1 < 0.5 && 0.5 < eta2 && eta2 <= 1.0) {
            return Err(format!(
                "need 0 < eta1 < 0.5 < eta2 <= 1, got {eta1}, {eta2}"
            ));
        }
        if !(0.0 < gamma1 && gamma1 < 1.0 && 1.0 < gamma2) {
            return Err(format!(
                "need 0 < gamma1 < 1 < gamma2, got {gamma1}, {gamma2}"
            ));
        }
        Ok(Settings {
            eta1,
            eta2,
            gamma1,
            gamma2,
            ..Default::default()
        })
    }

    pub fn with_linearised_trials(mut self, on: bool) -> Self {
        self.linearise_trials = on;
        self
    }

    pub fn with_max_iterations(mut self, n: usize) -> Self {
        self.max_iterations = n.max(1);
        self
    }
}

/// Why a solve stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Termination {
    CostTolerance,
    StepTolerance,
    GradientTolerance,
    ZeroResidual,
    MaxIterations,
    Cancelled,
    NonFinite,
}

impl Termination {
    pub fn as_str(self) -> &'static str {
        match self {
            Termination::CostTolerance => "cost_tolerance",
            Termination::StepTolerance => "step_tolerance",
            Termination::GradientTolerance => "gradient_tolerance",
            Termination::ZeroResidual => "zero_residual",
            Termination::MaxIterations => "max_iterations",
            Termination::Cancelled => "cancelled",
            Termination::NonFinite => "non_finite",
        }
    }

    pub fn converged(self) -> bool {
        matches!(
            self,
            Termination::CostTolerance
                | Termination::StepTolerance
                | Termination::GradientTolerance
                | Termination::ZeroResidual
        )
    }
}

/// The outcome of one solve.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    pub x: Vec<f64>,
    /// `0.5 * sum r^2` at `x`.
    pub cost: f64,
    /// Accepted steps.
    pub iterations: usize,
    /// Objective evaluations (each normal-equation build counts once too).
    pub evaluations: usize,
    pub termination: Termination,
    /// Cost after each accepted step, starting with the initial cost.
    pub cost_history: Vec<f64>,
}

/// Box bounds on the variables.
#[derive(Debug, Clone, PartialEq)]
pub struct Bounds {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

impl Bounds {
    pub fn clamp(&self, x: &mut [f64]) {
        for (k, v) in x.iter_mut().enumerate() {
            *v = v.clamp(self.lower[k], self.upper[k]);
        }
    }

    /// Indices of variables at a bound (within a relative margin).
    pub fn at_bound(&self, x: &[f64]) -> Vec<bool> {
        x.iter()
            .enumerate()
            .map(|(k, v)| {
                let w = (self.upper[k] - self.lower[k]).abs().max(1e-300);
                (v - self.lower[k]).abs() <= 1e-9 * w || (self.upper[k] - v).abs() <= 1e-9 * w
            })
            .collect()
    }
}

/// Cooperative cancellation, checked once per iteration.
#[derive(Debug, Default, Clone, Copy)]
pub struct Control<'a> {
    pub cancel: Option<&'a AtomicBool>,
}

impl Control<'_> {
    pub fn cancelled(&self) -> bool {
        self.cancel.is_some_and(|c| c.load(Ordering::Relaxed))
    }
}

/// Runs the chosen solver.
pub fn solve(
    kind: SolverKind,
    problem: &mut Problem,
    x0: &[f64],
    bounds: &Bounds,
    settings: &Settings,
    control: Control<'_>,
) -> Report {
    match kind {
        SolverKind::TrustRegion => tr::minimize(problem, x0, bounds, settings, control),
        SolverKind::LevenbergMarquardt => lm::minimize(problem, x0, bounds, settings, control),
    }
}

/// Shared state: the point, its cost and normal equations, the scaling and the active set.
pub(crate) struct Linearised {
    pub dim: usize,
    pub x: Vec<f64>,
    pub cost: f64,
    pub h: Vec<f64>,
    pub g: Vec<f64>,
    pub scale: Vec<f64>,
}

impl Linearised {
    pub fn new(problem: &mut Problem, x0: &[f64], bounds: &Bounds) -> Self {
        let dim = problem.dim();
        let mut x = x0.to_vec();
        bounds.clamp(&mut x);
        let mut s = Linearised {
            dim,
            x,
            cost: 0.0,
            h: vec![0.0; dim * dim],
            g: vec![0.0; dim],
            scale: vec![0.0; dim],
        };
        s.relinearise(problem);
        s
    }

    pub fn relinearise(&mut self, problem: &mut Problem) {
        self.cost = problem.normal(&self.x, &mut self.h, &mut self.g);
        for k in 0..self.dim {
            let d = self.h[k * self.dim + k].sqrt();
            self.scale[k] = self.scale[k].max(d);
        }
        let floor = self.scale.iter().cloned().fold(0.0, f64::max) * 1e-12;
        for d in &mut self.scale {
            if *d <= floor {
                *d = floor.max(1e-300);
            }
        }
    }

    /// Variables free to move: not held at a bound by an outward gradient, and seen by the
    /// data at all (a zero Jacobian column has only round-off for a gradient).
    pub fn free(&self, bounds: &Bounds) -> Vec<usize> {
        let n = self.dim;
        let dmax = (0..n).map(|k| self.h[k * n + k]).fold(0.0, f64::max).sqrt();
        (0..self.dim)
            .filter(|&k| self.h[k * n + k].max(0.0).sqrt() > 1e-10 * dmax)
            .filter(|&k| {
                let at_lo = self.x[k] <= bounds.lower[k] && self.g[k] > 0.0;
                let at_hi = self.x[k] >= bounds.upper[k] && self.g[k] < 0.0;
                !(at_lo || at_hi)
            })
            .collect()
    }

    /// Infinity norm of the scaled projected gradient.
    pub fn projected_gradient(&self, bounds: &Bounds) -> f64 {
        self.free(bounds)
            .iter()
            .map(|&k| (self.g[k] / self.scale[k]).abs())
            .fold(0.0, f64::max)
    }

    /// The quadratic model's decrease `-(g.dx + dx.H.dx / 2)` for a step `dx`.
    pub fn predicted(&self, dx: &[f64]) -> f64 {
        let n = self.dim;
        let mut q = 0.0;
        for a in 0..n {
            let mut hd = 0.0;
            for c in 0..n {
                hd += self.h[a * n + c] * dx[c];
            }
            q += dx[a] * (self.g[a] + 0.5 * hd);
        }
        -q
    }

    /// Scaled Euclidean norm `|D v|`.
    pub fn scaled_norm(&self, v: &[f64]) -> f64 {
        v.iter()
            .zip(&self.scale)
            .map(|(a, d)| (a * d) * (a * d))
            .sum::<f64>()
            .sqrt()
    }

    /// Scaled Hessian and gradient restricted to `free`.
    pub fn scaled_free(&self, free: &[usize]) -> (DMatrix<f64>, DVector<f64>) {
        let k = free.len();
        let n = self.dim;
        let hs = DMatrix::from_fn(k, k, |a, c| {
            let (i, j) = (free[a], free[c]);
            self.h[i * n + j] / (self.scale[i] * self.scale[j])
        });
        let gs = DVector::from_fn(k, |a, _| self.g[free[a]] / self.scale[free[a]]);
        (hs, gs)
    }

    /// The trial point `clamp(x + dx)` and the step actually taken.
    pub fn trial(
        &self,
        free: &[usize],
        step_free: &[f64],
        bounds: &Bounds,
    ) -> (Vec<f64>, Vec<f64>) {
        let mut xt = self.x.clone();
        for (a, &k) in free.iter().enumerate() {
            xt[k] += step_free[a];
        }
        bounds.clamp(&mut xt);
        let dx: Vec<f64> = xt.iter().zip(&self.x).map(|(a, b)| a - b).collect();
        (xt, dx)
    }
}

/// Exact solution of the scaled trust-region subproblem `min g.s + s.H.s/2, |s| <= radius`
/// by the eigen-decomposition of `H` and Newton's method on the secular equation; singular
/// directions are left alone (pseudo-inverse).
pub(crate) fn trust_region_step(h: DMatrix<f64>, g: &DVector<f64>, radius: f64) -> DVector<f64> {
    let eig = SymmetricEigen::new(h);
    let lmax = eig.eigenvalues.iter().cloned().fold(0.0, f64::max);
    let tiny = lmax * 1e-13;
    let a = eig.eigenvectors.transpose() * g;
    let anorm = a.norm();
    let lam: Vec<f64> = eig.eigenvalues.iter().map(|v| v.max(0.0)).collect();
    // For least squares g lies in the range of J^T, so a null direction of H carries no
    // gradient: whatever shows there is round-off and must not move the point.
    let keep: Vec<bool> = (0..a.len()).map(|i| lam[i] > tiny).collect();
    let norm_at = |mu: f64| -> (f64, f64) {
        let (mut s2, mut ds2) = (0.0, 0.0);
        for i in 0..a.len() {
            if !keep[i] {
                continue;
            }
            let den = lam[i] + mu;
            if den <= 0.0 {
                return (f64::INFINITY, 0.0);
            }
            s2 += a[i] * a[i] / (den * den);
            ds2 += -2.0 * a[i] * a[i] / (den * den * den);
        }
        (s2.sqrt(), ds2)
    };
    let (n0, _) = norm_at(0.0);
    let mu = if n0 <= radius {
        0.0
    } else {
        let (mut lo, mut hi) = (0.0, anorm / radius + lmax);
        let mut mu = if n0.is_finite() {
            0.0
        } else {
            anorm / radius * 1e-3
        };
        for _ in 0..60 {
            let (sn, ds2) = norm_at(mu);
            if (sn - radius).abs() <= 1e-4 * radius {
                break;
            }
            if sn > radius {
                lo = mu;
            } else {
                hi = mu;
            }
            // Newton on phi(mu) = 1/|s| - 1/radius.
            let dsn = ds2 / (2.0 * sn);
            let phi = 1.0 / sn - 1.0 / radius;
            let dphi = -dsn / (sn * sn);
            let mut next = if sn.is_finite() && dphi != 0.0 {
                mu - phi / dphi
            } else {
                f64::NAN
            };
            if !(next > lo && next < hi) {
                next = if lo == 0.0 && !sn.is_finite() {
                    (lo + hi) * 1e-3 + f64::MIN_POSITIVE
                } else {
                    0.5 * (lo + hi)
                };
            }
            mu = next;
        }
        mu
    };
    let mut coef = DVector::zeros(a.len());
    for i in 0..a.len() {
        if keep[i] && lam[i] + mu > 0.0 {
            coef[i] = -a[i] / (lam[i] + mu);
        }
    }
    eig.eigenvectors * coef
}

/// Shared convergence test after an accepted step.
pub(crate) fn converged_after_step(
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
    if (2.0 * state.cost / residuals.max(1) as f64).sqrt() < 1e-11 {
        return Some(Termination::ZeroResidual);
    }
    if (prev_cost - state.cost).abs() <= settings.ftol * prev_cost {
        return Some(Termination::CostTolerance);
    }
    let xn = state.scaled_norm(&state.x);
    if state.scaled_norm(dx) <= settings.xtol * (settings.xtol + xn) {
        return Some(Termination::StepTolerance);
    }
    if state.projected_gradient(bounds) <= settings.gtol * (2.0 * state.cost).sqrt().max(1e-300) {
        return Some(Termination::GradientTolerance);
    }
    None
}
