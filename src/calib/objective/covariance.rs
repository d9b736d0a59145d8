//! What the estimate's covariance needs from 3DCAL beyond `J^T J`: how the measured points move
//! it. `B = d(measured distances)/d(measured points)` (`dl_ij / dm_i = um_ij^T`,
//! `dl_ij / dm_j = -um_ij^T`, `um_ij = (m_i - m_j)/|m_i - m_j|`), so that with measurement noise
//! `sigma^2 I` on the points `Cov(e) = sigma^2 (J^T J)^-1 (J^T B)(J^T B)^T (J^T J)^-1`.
//!
//! `jtb_gram` forms `(J^T B)(J^T B)^T` without `J^T B`: point `i`'s block of columns,
//! `b_i = sum_j (u_ij^T (J_i - J_j)) um_ij^T` (m x 3), adds `b_i b_i^T`. `jt_b` is the
//! reference it is tested against.

use super::accumulate::PARALLEL_CHUNKS;
use super::pairs::diff_row;
use super::{Problem, Residuals};
use crate::calib::solve::Interrupt;
use nalgebra::Vector3;
use rayon::prelude::*;

/// What the `J^T B` passes read: the model points and their Jacobians (as `forward` left them),
/// the measured points, each row's point, the error count and the stop.
pub(super) struct PairPass<'a> {
    pts: &'a [Vector3<f64>],
    jac: &'a [f64],
    meas: &'a [Vector3<f64>],
    pose: &'a [usize],
    m: usize,
    stop: &'a Interrupt,
}

impl PairPass<'_> {
    /// Point `i`'s 3 x m block of Jacobian rows.
    fn jac(&self, i: usize) -> &[f64] {
        let w = 3 * self.m;
        &self.jac[i * w..(i + 1) * w]
    }

    /// Pair `(i, j)`'s Jacobian row `u^T (J_i - J_j)` into `g`, and its measured unit vector.
    #[inline(always)]
    fn pair(&self, i: usize, j: usize, g: &mut [f64]) -> Vector3<f64> {
        let d = self.pts[i] - self.pts[j];
        let l = d.norm();
        let u = if l > 0.0 { d / l } else { Vector3::zeros() };
        diff_row(self.jac(i), self.jac(j), &u, g);
        let dm = self.meas[i] - self.meas[j];
        let lm = dm.norm();
        if lm > 0.0 { dm / lm } else { Vector3::zeros() }
    }
}

impl Problem {
    /// Forwards `x` with Jacobians for the `J^T B` passes; false where they do not apply (the
    /// positions objective, 1D data).
    fn forward_pairs(&mut self, x: &[f64]) -> bool {
        if !matches!(self.residuals, Residuals::Pairs { .. }) {
            return false;
        }
        self.forward(x, true);
        true
    }

    /// The inputs of the `J^T B` passes, as `forward_pairs` left them.
    pub(super) fn pair_pass(&self) -> PairPass<'_> {
        PairPass {
            pts: &self.pts,
            jac: &self.jac,
            meas: self.measured_points(),
            pose: &self.point,
            m: self.selection.len(),
            stop: &self.interrupt,
        }
    }

    /// For 3DCAL: `J^T B`, dim x 3N (row-major): the reference `jtb_gram` is tested against
    /// (the covariance uses that).
    #[cfg(test)]
    pub fn jt_b(&mut self, x: &[f64]) -> Option<Vec<f64>> {
        if !self.forward_pairs(x) {
            return None;
        }
        let p = self.pair_pass();
        let (n, m) = (p.pts.len(), p.m);
        let run = |&r: &(usize, usize)| pair_blocks(&p, r);
        let chunks = self.chunks(PARALLEL_CHUNKS);
        let parts: Vec<Vec<f64>> = if self.parallel_for(6 * m * self.residual_count()) {
            chunks.par_iter().map(run).collect()
        } else {
            chunks.iter().map(run).collect()
        };
        if self.interrupt.is_set() {
            return None;
        }
        // Parts hold per-point blocks (point, parameter, axis); return parameter rows.
        let mut total = vec![0.0; m * 3 * n];
        for p in parts {
            for i in 0..n {
                for c in 0..m {
                    for k in 0..3 {
                        total[c * 3 * n + 3 * i + k] += p[i * 3 * m + 3 * c + k];
                    }
                }
            }
        }
        Some(total)
    }

    /// For 3DCAL: `(J^T B)(J^T B)^T` (dim x dim, row-major) without forming `J^T B`: point
    /// `i`'s block of columns is built and folded in one point at a time, so the memory is
    /// O(dim^2) per chunk of points instead of O(dim N). Each pair is visited from both ends
    /// (twice the work of `jt_b`, none of its dim x 3N buffers).
    pub fn jtb_gram(&mut self, x: &[f64]) -> Option<Vec<f64>> {
        if !self.forward_pairs(x) {
            return None;
        }
        let p = self.pair_pass();
        let (n, m) = (p.pts.len(), p.m);
        let work = 12 * m * self.residual_count();
        if !self.parallel_for(work) {
            return gram_once(&p);
        }
        let per = n.div_ceil(PARALLEL_CHUNKS).max(1);
        let chunks: Vec<(usize, usize)> = (0..n.div_ceil(per))
            .map(|k| (k * per, ((k + 1) * per).min(n)))
            .collect();
        let run = |&r: &(usize, usize)| point_grams(&p, r);
        let parts: Vec<Vec<f64>> = if self.parallel_for(work) {
            chunks.par_iter().map(run).collect()
        } else {
            chunks.iter().map(run).collect()
        };
        if self.interrupt.is_set() {
            return None;
        }
        let mut total = vec![0.0; m * m];
        for part in parts {
            total.iter_mut().zip(part).for_each(|(t, v)| *t += v);
        }
        mirror_upper(&mut total, m);
        Some(total)
    }
}

/// `sum_i b_i b_i^T` (upper triangle, m x m) over the points `lo..hi`, each `b_i` summed over
/// all its pairs `(i, j)`, both orders. Stops early when the pass's stop is set.
fn point_grams(p: &PairPass<'_>, (lo, hi): (usize, usize)) -> Vec<f64> {
    let (n, m) = (p.pts.len(), p.m);
    let mut c = vec![0.0; m * m];
    let mut g = vec![0.0; m];
    let mut b = vec![0.0; 3 * m];
    for i in lo..hi {
        if p.stop.is_set() {
            break;
        }
        b.iter_mut().for_each(|v| *v = 0.0);
        for j in 0..n {
            if p.pose[i] == p.pose[j] {
                continue;
            }
            let um = p.pair(i, j, &mut g);
            for (k, &gk) in g.iter().enumerate() {
                b[3 * k] += gk * um.x;
                b[3 * k + 1] += gk * um.y;
                b[3 * k + 2] += gk * um.z;
            }
        }
        add_block_gram(&b, m, &mut c);
    }
    c
}

/// `c += b b^T` (upper triangle) for one point's block `b` (parameter by axis, `3 m` values).
#[inline(always)]
fn add_block_gram(b: &[f64], m: usize, c: &mut [f64]) {
    for a in 0..m {
        let ba = &b[3 * a..3 * a + 3];
        for e in a..m {
            let be = &b[3 * e..3 * e + 3];
            c[a * m + e] += ba[0] * be[0] + ba[1] * be[1] + ba[2] * be[2];
        }
    }
}

/// Copies the upper triangle of the m x m row-major `c` into its lower one.
fn mirror_upper(c: &mut [f64], m: usize) {
    for a in 0..m {
        for e in 0..a {
            c[a * m + e] = c[e * m + a];
        }
    }
}

/// Point `i`'s block of `J^T B` (point-major: `3 m` values a point, parameter by axis) from the
/// pairs `(i, j)`, `lo <= i < hi < j` apart from repeated readings of one pose: pair `(i, j)`'s
/// row `g = u^T (J_i - J_j)` adds `g um^T` to point `i`'s block and subtracts it from point
/// `j`'s (the pair's two entries of `B` are `um^T` and `-um^T`). Stops early when the pass's
/// stop is set.
fn pair_blocks(p: &PairPass<'_>, (lo, hi): (usize, usize)) -> Vec<f64> {
    let n = p.pts.len();
    let w = 3 * p.m;
    let mut b = vec![0.0; w * n];
    let mut g = vec![0.0; p.m];
    for i in lo..hi {
        if p.stop.is_set() {
            break;
        }
        for j in i + 1..n {
            if p.pose[i] == p.pose[j] {
                continue;
            }
            let um = p.pair(i, j, &mut g);
            let (head, tail) = b.split_at_mut(j * w);
            let (bi, bj) = (&mut head[i * w..(i + 1) * w], &mut tail[..w]);
            for (k, &gk) in g.iter().enumerate() {
                for e in 0..3 {
                    let v = gk * um[e];
                    bi[3 * k + e] += v;
                    bj[3 * k + e] -= v;
                }
            }
        }
    }
    b
}

/// `Problem::jtb_gram` on one thread, visiting each pair once (`pair_blocks`). All `N` blocks
/// are held (`3 m N` values), so this is for the problems too small to spread over threads.
pub(super) fn gram_once(p: &PairPass<'_>) -> Option<Vec<f64>> {
    let b = pair_blocks(p, (0, p.pts.len()));
    if p.stop.is_set() {
        return None;
    }
    let m = p.m;
    let mut c = vec![0.0; m * m];
    for blk in b.chunks_exact(3 * m) {
        add_block_gram(blk, m, &mut c);
    }
    mirror_upper(&mut c, m);
    Some(c)
}
