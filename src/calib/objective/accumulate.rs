//! The normal equations without the Jacobian: `J^T J = sum_k g_k g_k^T`, `J^T r = sum_k r_k g_k`
//! and the cost `0.5 sum_k r_k^2` over the residual rows `k` (a 12.5 M x p Jacobian is never
//! stored).
//!
//! Rows of `[J r]` are gathered `BLOCK_ROWS` at a time and folded in by one `[J r]^T [J r]`
//! product (`gram::add_gram`). The rows are split into fixed tasks of about `ROWS_PER_TASK`
//! (pairs by equal pair counts, points by equal point counts), run in parallel a batch of
//! `TASK_BATCH` at a time, and their partial sums added in task order, so the sums do not depend
//! on the thread count. The `Interrupt` is read before every batch: a pass it stops is not
//! finite (and is not remembered).

use super::{Problem, Residuals, gram};
use rayon::prelude::*;

/// Rows handled per flush of the gathered Jacobian block.
const BLOCK_ROWS: usize = 128;
/// Residual rows per parallel work unit (fixed, so sums are thread-count independent).
const ROWS_PER_TASK: usize = 1 << 11;
/// Fixed number of chunks for the parallel one-off passes (statistics, covariance).
pub(super) const PARALLEL_CHUNKS: usize = 8;
/// Tasks whose partial sums are held at once (see `Problem::sum`).
const TASK_BATCH: usize = 64;
/// Least work (multiply-adds, roughly) of one pass that is spread over threads: below it a pass
/// takes well under a millisecond on one core, less than waking other threads can save (and the
/// thread pool is not even started). The tasks are the same either way, so are the sums.
const PARALLEL_MIN_WORK: usize = 1 << 22;

/// Partial sums of one block of residual rows.
#[derive(Clone)]
pub(super) struct Partial {
    cost: f64,
    jtj: Vec<f64>,
    jtr: Vec<f64>,
}

impl Partial {
    fn new(dim: usize) -> Self {
        Partial {
            cost: 0.0,
            jtj: vec![0.0; dim * dim],
            jtr: vec![0.0; dim],
        }
    }
}

/// Gathered rows of `[J r]`, row by row (row `k` at `g[k * (dim + 1)..]`: `dim` Jacobian
/// entries, then the residual), and the running `[J r]^T [J r]` of the rows flushed so far.
pub(super) struct Gather {
    dim: usize,
    pub(super) rows: usize,
    g: Vec<f64>,
    /// `(dim + 1)^2`, column-major: `J^T J`, with `J^T r` as its last column.
    acc: Vec<f64>,
}

impl Gather {
    fn new(dim: usize) -> Self {
        Gather {
            dim,
            rows: 0,
            g: vec![0.0; (dim + 1) * BLOCK_ROWS],
            acc: vec![0.0; (dim + 1) * (dim + 1)],
        }
    }

    /// Gathered row `row`: `dim` Jacobian entries, then the residual.
    #[inline(always)]
    pub(super) fn row(&mut self, row: usize) -> &mut [f64] {
        let w = self.dim + 1;
        &mut self.g[row * w..(row + 1) * w]
    }

    /// Counts `k` more gathered rows, flushing when another `k` would not fit.
    #[inline(always)]
    pub(super) fn advance(&mut self, k: usize) {
        self.rows += k;
        if self.rows + k > BLOCK_ROWS {
            self.flush();
        }
    }

    /// Folds the gathered rows into the running sums.
    fn flush(&mut self) {
        gram::add_gram(
            &self.g,
            self.dim + 1,
            self.rows,
            self.dim + 1,
            &mut self.acc,
        );
        self.rows = 0;
    }

    /// Flushes, then writes the sums as `out`'s `J^T J` (upper triangle) and `J^T r`.
    fn finish(&mut self, out: &mut Partial) {
        self.flush();
        let (m, n) = (self.dim, self.dim + 1);
        for a in 0..m {
            for c in a..m {
                out.jtj[a * m + c] = self.acc[c * n + a];
            }
            out.jtr[a] = self.acc[m * n + a];
        }
    }
}

impl Problem {
    /// Cost at `x`, and `J^T J` (row-major, dim x dim, full) and `J^T r` written into the buffers.
    /// The last result is kept, so asking again at the same point costs nothing.
    pub fn normal(&mut self, x: &[f64], jtj: &mut [f64], jtr: &mut [f64]) -> f64 {
        if let Some((cx, cost, h, g)) = &self.last_normal
            && cx.as_slice() == x
        {
            jtj.copy_from_slice(h);
            jtr.copy_from_slice(g);
            return *cost;
        }
        self.forward(x, true);
        let dim = self.dim();
        let mut acc = Partial::new(dim);
        let cost = self.sum(x, Some(&mut acc));
        for a in 0..dim {
            for c in 0..dim {
                jtj[a * dim + c] = if c >= a {
                    acc.jtj[a * dim + c]
                } else {
                    acc.jtj[c * dim + a]
                };
            }
        }
        jtr.copy_from_slice(&acc.jtr);
        if cost.is_finite() {
            self.last_normal = Some((x.to_vec(), cost, jtj.to_vec(), jtr.to_vec()));
        }
        cost
    }

    /// Whether a pass of about `work` multiply-adds is spread over threads.
    pub(super) fn parallel_for(&self, work: usize) -> bool {
        self.parallel && work >= PARALLEL_MIN_WORK
    }

    /// Sums cost (and normal equations when `acc` is given) over all residual rows.
    pub(super) fn sum(&self, x: &[f64], acc: Option<&mut Partial>) -> f64 {
        let tasks = self.tasks();
        let with_jac = acc.is_some();
        let dim = self.dim();
        let run = |t: &(usize, usize)| {
            let mut part = Partial::new(if with_jac { dim } else { 0 });
            self.sum_rows(x, *t, with_jac, &mut part);
            part
        };
        // Tasks run a batch at a time and their partial sums are added in task order: the
        // result does not depend on the thread count, and at most `TASK_BATCH` partials
        // (dim x dim each) are held at once, however many rows there are.
        let mut cost = 0.0;
        let mut acc = acc;
        let per_row = if with_jac { dim * dim / 2 + 3 * dim } else { 8 };
        let parallel = self.parallel_for(per_row * self.residual_count());
        for batch in tasks.chunks(TASK_BATCH) {
            if self.interrupt.is_set() {
                return f64::NAN;
            }
            let parts: Vec<Partial> = if parallel && batch.len() > 1 {
                batch.par_iter().map(run).collect()
            } else {
                batch.iter().map(run).collect()
            };
            for p in &parts {
                cost += p.cost;
                if let Some(acc) = acc.as_deref_mut() {
                    for (a, b) in acc.jtj.iter_mut().zip(&p.jtj) {
                        *a += b;
                    }
                    for (a, b) in acc.jtr.iter_mut().zip(&p.jtr) {
                        *a += b;
                    }
                }
            }
        }
        if let Some(acc) = acc {
            acc.cost = cost;
        }
        cost
    }

    /// Splits the rows into fixed tasks of about `ROWS_PER_TASK` residual rows.
    fn tasks(&self) -> Vec<(usize, usize)> {
        let n = self.meas.points();
        match &self.residuals {
            Residuals::Radial => vec![(0, n)],
            Residuals::Positions { .. } => {
                let per = (ROWS_PER_TASK / 3).max(1);
                (0..n.div_ceil(per))
                    .map(|k| (k * per, ((k + 1) * per).min(n)))
                    .collect()
            }
            Residuals::Pairs { .. } => self.chunks(self.residual_count().div_ceil(ROWS_PER_TASK)),
        }
    }

    /// The cost (and, `with_jac`, the normal equations' upper triangle) of the rows of one
    /// task: the points `rows.0..rows.1` (radial, positions) or the pairs from them (pairs).
    fn sum_rows(&self, x: &[f64], rows: (usize, usize), with_jac: bool, out: &mut Partial) {
        let mut gather = if with_jac {
            Some(Gather::new(self.dim()))
        } else {
            None
        };
        let cost = match &self.residuals {
            Residuals::Positions { frame, .. } => self.position_rows(frame, x, rows, &mut gather),
            Residuals::Pairs { measured } => {
                self.pair_rows(measured.as_deref().map(|v| &v[..]), rows, &mut gather)
            }
            Residuals::Radial => self.radial_rows(x, rows, &mut gather),
        };
        if let Some(g) = gather.as_mut() {
            g.finish(out);
        }
        out.cost = 0.5 * cost;
    }
}
