//! The linearisation both solvers keep: the point, its cost and normal equations `H`, `g`, the
//! running column scaling `D` and the active set of the box Omega.

use super::{Bounds, LeastSquares};
use nalgebra::{DMatrix, DVector};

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
    pub fn new<P: LeastSquares + ?Sized>(problem: &mut P, x0: &[f64], bounds: &Bounds) -> Self {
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

    pub fn relinearise<P: LeastSquares + ?Sized>(&mut self, problem: &mut P) {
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

    /// The scaled model over `free` when the other variables move by `held` (zero outside the
    /// held set): Hessian `H_ff` and gradient `g_f + H_fh held_h`, both in units of `D`.
    pub fn reduced(&self, free: &[usize], held: &[f64]) -> (DMatrix<f64>, DVector<f64>) {
        let k = free.len();
        let n = self.dim;
        let hs = DMatrix::from_fn(k, k, |a, c| {
            let (i, j) = (free[a], free[c]);
            self.h[i * n + j] / (self.scale[i] * self.scale[j])
        });
        let gs = DVector::from_fn(k, |a, _| {
            let i = free[a];
            let coupled: f64 = (0..n).map(|c| self.h[i * n + c] * held[c]).sum();
            (self.g[i] + coupled) / self.scale[i]
        });
        (hs, gs)
    }
}
