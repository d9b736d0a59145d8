//! 1DCAL's radial distances (eq. 3.11): residuals `|p_e - p_i| - r_i` over the variables
//! `(e, p_e)`, the encoder location `p_e` (absolute mm) stored after the selected errors. Row of
//! the Jacobian: `[-u_i^T J_i, u_i^T]` with `u_i = (p_e - p_i)/|p_e - p_i|`.

use super::accumulate::Gather;
use super::{MeasuredValues, Problem, ResidualSummary};
use nalgebra::Vector3;

/// The encoder location stored after the `m` error variables.
pub fn encoder(x: &[f64], m: usize) -> Vector3<f64> {
    Vector3::new(x[m], x[m + 1], x[m + 2])
}

impl Problem {
    /// The measured radii (empty for 3D data).
    fn radii(&self) -> &[f64] {
        match &self.meas.values {
            MeasuredValues::Radii(r) => r,
            MeasuredValues::Points(_) => &[],
        }
    }

    /// `sum r^2` over the points `lo..hi`, gathering their rows of `[J r]`.
    pub(super) fn radial_rows(
        &self,
        x: &[f64],
        (lo, hi): (usize, usize),
        gather: &mut Option<Gather>,
    ) -> f64 {
        let m = self.selection.len();
        let radii = self.radii();
        let pe = encoder(x, m);
        let mut cost = 0.0;
        for i in lo..hi {
            let d = pe - self.pts[i];
            let l = d.norm();
            let r = l - radii[i];
            cost += r * r;
            if let Some(g) = gather.as_mut() {
                let u = if l > 0.0 { d / l } else { Vector3::zeros() };
                let ji = &self.jac[i * 3 * m..(i + 1) * 3 * m];
                let row = g.row(g.rows);
                for c in 0..m {
                    row[c] = -(u.x * ji[c] + u.y * ji[m + c] + u.z * ji[2 * m + c]);
                }
                for k in 0..3 {
                    row[m + k] = u[k];
                }
                row[m + 3] = r;
                g.advance(1);
            }
        }
        cost
    }

    /// Every point's radial residual at the current points and the encoder in `x`.
    pub(super) fn radial_residuals(&self, x: &[f64], out: &mut Vec<f64>) {
        let pe = encoder(x, self.selection.len());
        for (p, r) in self.pts.iter().zip(self.radii()) {
            out.push((pe - p).norm() - r);
        }
    }

    /// RMS and largest magnitude of the radial residuals at `x`, and each point's residual.
    pub(super) fn radial_summary(&mut self, x: &[f64]) -> ResidualSummary {
        let count = self.residual_count().max(1) as f64;
        let r = self.residuals(x);
        let ss: f64 = r.iter().map(|v| v * v).sum();
        ResidualSummary {
            rms: (ss / count).sqrt(),
            max_abs: r.iter().fold(0.0, |m, v| m.max(v.abs())),
            per_point: r,
        }
    }
}
