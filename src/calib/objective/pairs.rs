//! 3DCAL's pair distances (eq. 3.9): residuals `dl_ij = |p_i - p_j| - |m_i - m_j|` over all
//! `N(N-1)/2` pairs `i < j` (less the pairs of one point, repeated readings), so the measuring
//! device's frame never enters. Row of the Jacobian: `u_ij^T (J_i - J_j)` with
//! `u_ij = (p_i - p_j)/|p_i - p_j|` and `J_i = dp_i/de`. The measured lengths `|m_i - m_j|` are
//! cached while there are at most `CACHE_PAIRS` of them.

use super::accumulate::{Gather, PARALLEL_CHUNKS};
use super::{Problem, ResidualSummary};
use nalgebra::Vector3;
use rayon::prelude::*;
use std::sync::Arc;

/// Largest pair count whose measured distances are cached (32 MB).
const CACHE_PAIRS: usize = 1 << 22;

/// The measured pair distances `|m_i - m_j|` in pair order (0,1),(0,2)..; `None` when there are
/// more than `CACHE_PAIRS`.
pub(super) fn measured_distances(p: &[Vector3<f64>]) -> Option<Arc<Vec<f64>>> {
    let n = p.len();
    if n * n.saturating_sub(1) / 2 > CACHE_PAIRS {
        return None;
    }
    let mut d = Vec::with_capacity(n * n.saturating_sub(1) / 2);
    for i in 0..n {
        for j in i + 1..n {
            d.push((p[i] - p[j]).norm());
        }
    }
    Some(Arc::new(d))
}

/// `out = u^T (J_i - J_j)` for row-major 3 x m point Jacobians (slices re-cut to `m` so the
/// loop runs without bounds checks).
#[inline(always)]
pub(super) fn diff_row(ji: &[f64], jj: &[f64], u: &Vector3<f64>, out: &mut [f64]) {
    let m = out.len();
    let (i0, i1, i2) = (&ji[..m], &ji[m..2 * m], &ji[2 * m..3 * m]);
    let (j0, j1, j2) = (&jj[..m], &jj[m..2 * m], &jj[2 * m..3 * m]);
    let (ux, uy, uz) = (u.x, u.y, u.z);
    for c in 0..m {
        out[c] = ux * (i0[c] - j0[c]) + uy * (i1[c] - j1[c]) + uz * (i2[c] - j2[c]);
    }
}

impl Problem {
    /// `parts` ranges of the outer index with about equal pair counts (fixed, so sums taken
    /// over them in order do not depend on the thread count).
    pub(super) fn chunks(&self, parts: usize) -> Vec<(usize, usize)> {
        let n = self.meas.points();
        let total = n * n.saturating_sub(1) / 2;
        let target = total.div_ceil(parts.max(1)).max(1);
        let mut out = Vec::new();
        let (mut start, mut rows) = (0, 0);
        for i in 0..n {
            rows += n - 1 - i;
            if rows >= target {
                out.push((start, i + 1));
                start = i + 1;
                rows = 0;
            }
        }
        if start < n {
            out.push((start, n));
        }
        out
    }

    /// `sum r^2` over the pairs `(i, j)`, `lo <= i < hi`, gathering their rows of `[J r]`.
    pub(super) fn pair_rows(
        &self,
        measured: Option<&[f64]>,
        (lo, hi): (usize, usize),
        gather: &mut Option<Gather>,
    ) -> f64 {
        let m = self.selection.len();
        let n = self.meas.points();
        let meas = self.measured_points();
        let pose = &self.point;
        let mut cost = 0.0;
        for i in lo..hi {
            let base = i * n - i * (i + 1) / 2;
            let ji = &self.jac[i * 3 * m..(i + 1) * 3 * m];
            for j in i + 1..n {
                if pose[i] == pose[j] {
                    continue;
                }
                let d = self.pts[i] - self.pts[j];
                let l = d.norm();
                let target = match measured {
                    Some(md) => md[base + j - i - 1],
                    None => (meas[i] - meas[j]).norm(),
                };
                let r = l - target;
                cost += r * r;
                if let Some(g) = gather.as_mut() {
                    let u = if l > 0.0 { d / l } else { Vector3::zeros() };
                    let jj = &self.jac[j * 3 * m..(j + 1) * 3 * m];
                    let row = g.row(g.rows);
                    diff_row(ji, jj, &u, &mut row[..m]);
                    row[m] = r;
                    g.advance(1);
                }
            }
        }
        cost
    }

    /// Every pair's residual in order (0,1),(0,2).. at the current points.
    pub(super) fn pair_residuals(&self, out: &mut Vec<f64>) {
        let n = self.meas.points();
        let p = self.measured_points();
        let pose = &self.point;
        for i in 0..n {
            for j in i + 1..n {
                if pose[i] == pose[j] {
                    continue;
                }
                out.push((self.pts[i] - self.pts[j]).norm() - (p[i] - p[j]).norm());
            }
        }
    }

    /// The pair residuals' RMS and largest magnitude, and each point's RMS over its pairs, at
    /// `x`: one pass, no residual vector stored.
    pub(super) fn pair_summary(&mut self, x: &[f64]) -> ResidualSummary {
        let n = self.meas.points();
        let count = self.residual_count().max(1) as f64;
        self.forward(x, false);
        let p = self.measured_points();
        let pts = &self.pts;
        let pose = &self.point;
        let run = |&(lo, hi): &(usize, usize)| {
            let (mut sq, mut max) = (vec![0.0; n], 0.0f64);
            for i in lo..hi {
                for j in i + 1..n {
                    if pose[i] == pose[j] {
                        continue;
                    }
                    let r = (pts[i] - pts[j]).norm() - (p[i] - p[j]).norm();
                    sq[i] += r * r;
                    sq[j] += r * r;
                    max = max.max(r.abs());
                }
            }
            (sq, max)
        };
        let chunks = self.chunks(PARALLEL_CHUNKS);
        let parts: Vec<(Vec<f64>, f64)> = if self.parallel_for(8 * self.residual_count()) {
            chunks.par_iter().map(run).collect()
        } else {
            chunks.iter().map(run).collect()
        };
        let mut sq = vec![0.0; n];
        let mut max_abs = 0.0f64;
        for (s, m) in parts {
            sq.iter_mut().zip(s).for_each(|(a, b)| *a += b);
            max_abs = max_abs.max(m);
        }
        let total: f64 = sq.iter().sum::<f64>() / 2.0;
        let mut repeats = vec![0usize; pose.iter().copied().max().map_or(0, |m| m + 1)];
        for &q in pose.iter() {
            repeats[q] += 1;
        }
        ResidualSummary {
            rms: (total / count).sqrt(),
            max_abs,
            per_point: sq
                .iter()
                .enumerate()
                .map(|(i, s)| (s / (n - repeats[pose[i]]).max(1) as f64).sqrt())
                .collect(),
        }
    }
}
