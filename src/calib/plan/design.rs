//! Greedy selection and Fedorov exchange for the I-optimal criterion `tr(W M^-1)`.
//!
//! Each candidate pose `i` adds `k` information rows `U_i` (`d x k`, columns are rows of the
//! linearised problem) to `M = sum U_i U_i^T`. With `C = M^-1` and `X = C U`, `S = I + U^T X`:
//! `C' = C - X S^-1 X^T` (Sherman-Morrison-Woodbury) and the criterion falls by
//! `tr(S^-1 X^T W X)`; removing a pose uses `S = I - U^T X` and the opposite signs. A greedy pass
//! from a small ridge `M0 = lambda diag(M_bar)` picks `N` poses one at a time; exchange passes
//! then take each chosen pose out in turn and put in the best candidate (itself included) until
//! a pass improves nothing. `C` is recomputed from `M` after each pass so rounding cannot drift.

use nalgebra::{DMatrix, Matrix3};
use rayon::prelude::*;

/// Ridge, relative to the mean information of one candidate, that starts the greedy pass.
const RIDGE: f64 = 1e-6;
/// An exchange must improve the criterion by this fraction to count.
const MIN_GAIN: f64 = 1e-9;
/// Most exchange passes.
const MAX_PASSES: usize = 6;

/// Information rows of every candidate: `k` columns of length `d` each, candidate by candidate.
#[derive(Debug, Clone)]
pub struct Candidates {
    pub dim: usize,
    pub k: usize,
    pub rows: Vec<f64>,
}

impl Candidates {
    pub fn len(&self) -> usize {
        self.rows.len() / (self.dim * self.k).max(1)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    fn u(&self, i: usize) -> &[f64] {
        let s = self.dim * self.k;
        &self.rows[i * s..(i + 1) * s]
    }

    /// `sum_i U_i U_i^T / count` over all candidates.
    pub fn mean_information(&self) -> DMatrix<f64> {
        let mut m = DMatrix::zeros(self.dim, self.dim);
        for i in 0..self.len() {
            add_outer(&mut m, self.u(i), self.dim, self.k, 1.0);
        }
        m / self.len().max(1) as f64
    }
}

fn add_outer(m: &mut DMatrix<f64>, u: &[f64], d: usize, k: usize, sign: f64) {
    for j in 0..k {
        let col = &u[j * d..(j + 1) * d];
        for a in 0..d {
            for b in 0..d {
                m[(a, b)] += sign * col[a] * col[b];
            }
        }
    }
}

/// Inverse of a symmetric positive definite matrix through its diagonal scaling and Cholesky;
/// `None` when it is singular.
pub fn spd_inverse(m: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = m.nrows();
    let d: Vec<f64> = (0..n).map(|k| m[(k, k)].max(0.0).sqrt()).collect();
    if d.iter().any(|v| *v <= 0.0 || !v.is_finite()) {
        return None;
    }
    let scaled = DMatrix::from_fn(n, n, |a, b| m[(a, b)] / (d[a] * d[b]));
    let inv = nalgebra::Cholesky::new(scaled)?.inverse();
    let out = DMatrix::from_fn(n, n, |a, b| inv[(a, b)] / (d[a] * d[b]));
    out.iter().all(|v| v.is_finite()).then_some(out)
}

/// `tr(W C)` for symmetric matrices.
pub fn trace_product(w: &DMatrix<f64>, c: &DMatrix<f64>) -> f64 {
    w.component_mul(c).sum()
}

/// Scratch for one evaluation: `X = C U` and `W X`, `d x k` column by column.
struct Scratch {
    x: Vec<f64>,
    wx: Vec<f64>,
}

/// `(tr(S^-1 X^T W X), X, S)` for adding (`sign = 1`) or removing (`-1`) rows `u`; `None` when
/// `S` is not invertible (removing a pose the rest cannot do without).
fn gain(
    c: &DMatrix<f64>,
    w: &DMatrix<f64>,
    u: &[f64],
    d: usize,
    k: usize,
    sign: f64,
    s: &mut Scratch,
) -> Option<(f64, Matrix3<f64>)> {
    for j in 0..k {
        let col = &u[j * d..(j + 1) * d];
        for a in 0..d {
            let mut acc = 0.0;
            for b in 0..d {
                acc += c[(a, b)] * col[b];
            }
            s.x[j * d + a] = acc;
        }
        for a in 0..d {
            let mut acc = 0.0;
            for b in 0..d {
                acc += w[(a, b)] * s.x[j * d + b];
            }
            s.wx[j * d + a] = acc;
        }
    }
    let mut sm: Matrix3<f64> = Matrix3::identity();
    let mut t: Matrix3<f64> = Matrix3::zeros();

    for a in 0..k {
        for b in 0..k {
            let (xa, ub) = (&s.x[a * d..(a + 1) * d], &u[b * d..(b + 1) * d]);
            let wxb = &s.wx[b * d..(b + 1) * d];
            sm[(a, b)] += sign * xa.iter().zip(ub).map(|(p, q)| p * q).sum::<f64>();
            t[(a, b)] = xa.iter().zip(wxb).map(|(p, q)| p * q).sum::<f64>();
        }
    }
    let inv = sm.try_inverse()?;
    if sign < 0.0 && (0..k).any(|j| sm[(j, j)] <= 1e-12) {
        return None;
    }
    Some(((inv * t).trace(), inv))
}

/// The design being built: chosen candidates, information, its inverse and the criterion.
#[derive(Debug, Clone)]
pub struct Design {
    pub chosen: Vec<usize>,
    info: DMatrix<f64>,
    ridge: DMatrix<f64>,
    c: DMatrix<f64>,
    w: DMatrix<f64>,
    used: Vec<bool>,
}

impl Design {
    /// An empty design over `cands`, scored by `w` (`d x d`, zero outside the errors' block).
    pub fn new(cands: &Candidates, w: DMatrix<f64>) -> Option<Self> {
        let mean = cands.mean_information();
        let ridge = DMatrix::from_fn(cands.dim, cands.dim, |a, b| {
            if a == b { RIDGE * mean[(a, a)] } else { 0.0 }
        });
        let c = spd_inverse(&ridge)?;
        Some(Design {
            chosen: Vec::new(),
            info: DMatrix::zeros(cands.dim, cands.dim),
            ridge,
            c,
            w,
            used: vec![false; cands.len()],
        })
    }

    /// The criterion `tr(W C)` (noise variance 1).
    pub fn criterion(&self) -> f64 {
        trace_product(&self.w, &self.c)
    }

    /// The best unused candidate to add (ties to the lower index) and its gain.
    fn best_addition(
        &self,
        cands: &Candidates,
        c: &DMatrix<f64>,
        allow: Option<usize>,
    ) -> Option<(usize, f64)> {
        let (d, k) = (cands.dim, cands.k);
        (0..cands.len())
            .into_par_iter()
            .with_min_len(64)
            .filter(|&i| !self.used[i] || Some(i) == allow)
            .map_init(
                || Scratch {
                    x: vec![0.0; d * k],
                    wx: vec![0.0; d * k],
                },
                |s, i| gain(c, &self.w, cands.u(i), d, k, 1.0, s).map(|(g, _)| (i, g)),
            )
            .flatten()
            .reduce_with(|a, b| {
                if b.1 > a.1 || (b.1 == a.1 && b.0 < a.0) {
                    b
                } else {
                    a
                }
            })
    }

    /// Applies a rank-k update of `c` for rows `u` (`sign` 1 adds, -1 removes).
    fn update(
        c: &mut DMatrix<f64>,
        w: &DMatrix<f64>,
        u: &[f64],
        d: usize,
        k: usize,
        sign: f64,
    ) -> bool {
        let mut s = Scratch {
            x: vec![0.0; d * k],
            wx: vec![0.0; d * k],
        };
        let Some((_, sinv)) = gain(c, w, u, d, k, sign, &mut s) else {
            return false;
        };
        for a in 0..d {
            for b in 0..d {
                let mut acc = 0.0;
                for p in 0..k {
                    for q in 0..k {
                        acc += s.x[p * d + a] * sinv[(p, q)] * s.x[q * d + b];
                    }
                }
                c[(a, b)] -= sign * acc;
            }
        }
        true
    }

    /// Adds candidate `i`.
    pub fn add(&mut self, cands: &Candidates, i: usize) {
        let (d, k) = (cands.dim, cands.k);
        Self::update(&mut self.c, &self.w, cands.u(i), d, k, 1.0);
        add_outer(&mut self.info, cands.u(i), d, k, 1.0);
        self.used[i] = true;
        self.chosen.push(i);
    }

    /// Greedy additions until the design holds `n` poses (or the candidates run out).
    pub fn grow(&mut self, cands: &Candidates, n: usize) {
        self.grow_until(cands, n, &|| false);
    }

    /// `grow`, stopping early once `stop` says so.
    pub fn grow_until(&mut self, cands: &Candidates, n: usize, stop: &dyn Fn() -> bool) {
        while self.chosen.len() < n && !stop() {
            match self.best_addition(cands, &self.c.clone(), None) {
                Some((i, _)) => self.add(cands, i),
                None => break,
            }
        }
    }

    /// Recomputes `C` from the information (without the ridge once it is invertible).
    pub fn refresh(&mut self) {
        if let Some(c) = spd_inverse(&self.info) {
            self.c = c;
        } else if let Some(c) = spd_inverse(&(&self.info + &self.ridge)) {
            self.c = c;
        }
    }

    /// Fedorov exchange passes; returns the number of swaps made.
    pub fn exchange(&mut self, cands: &Candidates) -> usize {
        self.exchange_until(cands, &|| false)
    }

    /// `exchange`, stopping early (between swaps) once `stop` says so.
    pub fn exchange_until(&mut self, cands: &Candidates, stop: &dyn Fn() -> bool) -> usize {
        self.refresh();
        let (d, k) = (cands.dim, cands.k);
        let mut swaps = 0;
        for _ in 0..MAX_PASSES {
            let mut improved = false;
            for pos in 0..self.chosen.len() {
                if stop() {
                    break;
                }
                let i = self.chosen[pos];
                let mut c_minus = self.c.clone();
                if !Self::update(&mut c_minus, &self.w, cands.u(i), d, k, -1.0) {
                    continue;
                }
                let here = self.criterion();
                let without = trace_product(&self.w, &c_minus);
                let Some((j, g)) = self.best_addition(cands, &c_minus, Some(i)) else {
                    continue;
                };
                if j != i && without - g < here * (1.0 - MIN_GAIN) {
                    Self::update(&mut c_minus, &self.w, cands.u(j), d, k, 1.0);
                    self.c = c_minus;
                    add_outer(&mut self.info, cands.u(i), d, k, -1.0);
                    add_outer(&mut self.info, cands.u(j), d, k, 1.0);
                    self.used[i] = false;
                    self.used[j] = true;
                    self.chosen[pos] = j;
                    swaps += 1;
                    improved = true;
                }
            }
            self.refresh();
            if !improved {
                break;
            }
        }
        swaps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A line fit `y = a + b t` with t in [-1, 1]: the I-optimal design for the mean squared
    /// prediction error over uniform t puts half the points at each end (one pose each here:
    /// candidates are distinct poses, so the four go to the two ends and their neighbours).
    #[test]
    fn a_straight_line_is_measured_at_its_ends() {
        let ts: Vec<f64> = (0..=20).map(|i| -1.0 + 0.1 * i as f64).collect();
        let rows: Vec<f64> = ts.iter().flat_map(|t| [1.0, *t]).collect();
        let cands = Candidates { dim: 2, k: 1, rows };
        // W = mean of [1 t]^T [1 t] over uniform t: diag(1, 1/3).
        let w = DMatrix::from_row_slice(2, 2, &[1.0, 0.0, 0.0, 1.0 / 3.0]);
        let mut d = Design::new(&cands, w.clone()).unwrap();
        d.grow(&cands, 4);
        d.exchange(&cands);
        let mut ends: Vec<f64> = d.chosen.iter().map(|&i| ts[i]).collect();
        ends.sort_by(f64::total_cmp);
        let want = [-1.0, -0.9, 0.9, 1.0];
        assert!(
            ends.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-9),
            "{ends:?}"
        );
        // C = diag(1/4, 1/(2 (1 + 0.81))), tr(W C) = 1/4 + 1/(3 * 3.62).
        assert!((d.criterion() - (0.25 + 1.0 / (3.0 * 3.62))).abs() < 1e-9);
    }

    #[test]
    fn rank_updates_match_a_fresh_inverse() {
        let rows: Vec<f64> = (0..40)
            .flat_map(|i| {
                let t = i as f64 * 0.37;
                [
                    1.0,
                    t.sin(),
                    t.cos(),
                    (2.0 * t).sin(),
                    0.5,
                    t.cos() * t.sin(),
                ]
            })
            .collect();
        let cands = Candidates { dim: 3, k: 2, rows };
        let w = DMatrix::identity(3, 3);
        let mut d = Design::new(&cands, w).unwrap();
        d.grow(&cands, 6);
        d.exchange(&cands);
        let fresh = spd_inverse(&d.info).unwrap();
        assert!((&fresh - &d.c).abs().max() < 1e-9 * fresh.abs().max());
        let mut dup = d.chosen.clone();
        dup.sort();
        dup.dedup();
        assert_eq!(dup.len(), 6, "a pose is chosen once");
    }
}
