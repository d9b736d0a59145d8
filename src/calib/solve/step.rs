//! Feasible steps in the box Omega.
//!
//! A method proposes the scaled step `s` of its model over the free variables (the trust-region
//! subproblem, or `(H + lambda I) s = -g`). If `x + s` leaves the box, clamping it breaks the
//! model's promise: the other components were chosen for the full move of the clipped ones, and
//! the clamped step can even predict an increase. Instead the step is followed only up to the
//! first bound it meets, the variables that meet a bound are held there, and the subproblem is
//! solved again for the rest at that point (gradient `g + H d` for the part `d` taken so far,
//! and for the trust region the radius that part leaves), repeated while more variables meet
//! bounds. Along the solution of a subproblem `(H + mu I) s = -g` with `H` positive
//! semi-definite the model decreases monotonically, so every leg gains and the whole path
//! predicts at least the decrease of the first leg, the scaled-back step.

use super::{Bounds, Linearised};
use nalgebra::{DMatrix, DVector, SymmetricEigen};

/// A step that stays in the box, with the model's prediction for it.
#[derive(Debug, Clone)]
pub(crate) struct Step {
    /// The trial point, inside the box; variables moved onto a bound sit exactly on it.
    pub xt: Vec<f64>,
    pub dx: Vec<f64>,
    /// The quadratic model's decrease for `dx`.
    pub pred: f64,
    /// `|D dx|`.
    pub scaled_norm: f64,
    /// Whether a bound stopped the method's own step.
    pub cut: bool,
}

impl Step {
    fn new(state: &Linearised, mut xt: Vec<f64>, bounds: &Bounds, cut: bool) -> Self {
        bounds.clamp(&mut xt);
        let dx: Vec<f64> = xt.iter().zip(&state.x).map(|(a, b)| a - b).collect();
        Step {
            pred: state.predicted(&dx),
            scaled_norm: state.scaled_norm(&dx),
            xt,
            dx,
            cut,
        }
    }
}

/// The model's scaled step over some free variables: given their scaled Hessian, their scaled
/// gradient and the squared scaled length `|D d|^2` already taken. `None` when the model cannot
/// be solved (e.g. a failed factorisation).
pub(crate) type Subproblem<'a> =
    dyn FnMut(DMatrix<f64>, &DVector<f64>, f64) -> Option<DVector<f64>> + 'a;

/// The feasible step of `solve`'s model over `free` (see the module notes), or `None` when the
/// model cannot be solved at the start.
pub(crate) fn feasible_step(
    state: &Linearised,
    free: &[usize],
    bounds: &Bounds,
    solve: &mut Subproblem<'_>,
) -> Option<Step> {
    let n = state.dim;
    let mut taken = vec![0.0; n];
    let mut xt = state.x.clone();
    let mut moving = free.to_vec();
    let mut cut = false;
    while !moving.is_empty() {
        let used = state.scaled_norm(&taken).powi(2);
        let (hs, gs) = state.reduced(&moving, &taken);
        let leg = solve(hs, &gs, used).and_then(|s| unscale(state, &moving, &s));
        let Some(leg) = leg else {
            if cut {
                break;
            }
            return None;
        };
        let (t, limiting) = fraction_inside(&xt, &leg, &moving, bounds);
        for &k in &moving {
            xt[k] += t * leg[k];
        }
        if limiting.is_none() {
            break;
        }
        cut = true;
        // Hold every variable the leg has brought to a bound it was heading for (at least the
        // one that limited it, so each leg holds one more).
        moving.retain(|&k| {
            let room = if leg[k] > 0.0 {
                bounds.upper[k] - xt[k]
            } else {
                xt[k] - bounds.lower[k]
            };
            let reached = room <= 1e-12 * (bounds.upper[k] - bounds.lower[k]);
            let stop = limiting == Some(k) || (leg[k] != 0.0 && reached);
            if stop {
                xt[k] = if leg[k] > 0.0 {
                    bounds.upper[k]
                } else {
                    bounds.lower[k]
                };
            }
            !stop
        });
        for k in 0..n {
            taken[k] = xt[k] - state.x[k];
        }
    }
    Some(Step::new(state, xt, bounds, cut))
}

/// The largest decrease the Gauss-Newton model of the free variables is seen to offer in the
/// box: the better of the feasible pseudo-inverse step and the Cauchy step (the model's
/// minimum along the scaled projected gradient, stopped at the box).
pub(crate) fn model_gain(state: &Linearised, free: &[usize], bounds: &Bounds) -> f64 {
    let mut gauss_newton =
        |h: DMatrix<f64>, g: &DVector<f64>, _: f64| Some(trust_region_step(h, g, f64::INFINITY));
    let newton = feasible_step(state, free, bounds, &mut gauss_newton).map_or(0.0, |s| s.pred);
    let cauchy = cauchy_step(state, free, bounds).map_or(0.0, |s| s.pred);
    newton.max(cauchy).max(0.0)
}

/// The model's minimiser along `-D^-2 g` over `free`, stopped at the first bound.
fn cauchy_step(state: &Linearised, free: &[usize], bounds: &Bounds) -> Option<Step> {
    let (hs, gs) = state.reduced(free, &vec![0.0; state.dim]);
    let curvature = gs.dot(&(&hs * &gs));
    let length = if curvature > 0.0 {
        gs.norm_squared() / curvature
    } else {
        return None;
    };
    let dir = unscale(state, free, &(-gs * length))?;
    let (t, _) = fraction_inside(&state.x, &dir, free, bounds);
    let xt = (0..state.dim).map(|k| state.x[k] + t * dir[k]).collect();
    Some(Step::new(state, xt, bounds, t < 1.0))
}

/// Full-length unscaled step from a scaled step over `free`; `None` if it is not finite.
fn unscale(state: &Linearised, free: &[usize], s: &DVector<f64>) -> Option<Vec<f64>> {
    let mut out = vec![0.0; state.dim];
    for (a, &k) in free.iter().enumerate() {
        out[k] = s[a] / state.scale[k];
    }
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// The largest `t` in `[0, 1]` with `x + t dx` in the box (over `moving`), and the variable
/// that limits it (`None` if the whole step fits).
fn fraction_inside(
    x: &[f64],
    dx: &[f64],
    moving: &[usize],
    bounds: &Bounds,
) -> (f64, Option<usize>) {
    let (mut t, mut limiting) = (1.0, None);
    for &k in moving {
        let d = dx[k];
        let room = if d > 0.0 {
            bounds.upper[k] - x[k]
        } else if d < 0.0 {
            bounds.lower[k] - x[k]
        } else {
            continue;
        };
        let tk = (room / d).max(0.0);
        if tk < t {
            (t, limiting) = (tk, Some(k));
        }
    }
    (t, limiting)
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
