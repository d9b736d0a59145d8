//! The positions objective (`Objective::Positions`): residuals over the `N` points with the
//! measuring device's rigid frame estimated as six extra variables.
//!
//! A closed-form rigid fit (`calib::rigid`) gives a reference frame, `v_i = R0 m_i + t0` in base
//! coordinates; the variables move the model points by a small rigid motion,
//! `r_i = Rd p_i + dt - v_i` with `Rd = Rz(rz) Ry(ry) Rx(rx)` (far from gimbal lock). The motion
//! acts on the model, so a rotation of the whole robot (theta1) or a lift (d1) is exactly one of
//! the frame's and the rank analysis sees the dependency. Rows of the Jacobian:
//! `dr_i/de = Rd J_i`, `dr_i/d(dt) = I`, and `dr_i/d(rx, ry, rz)` the columns
//! `Rz Ry (x × Rx p_i)`, `Rz (y × Ry Rx p_i)`, `z × Rd p_i`. The frame reported maps measured
//! points into the base, `p = R m + t` with `R = Rd^T R0`, `t = Rd^T (t0 - dt)`. The cost is O(N)
//! per evaluation instead of O(N^2). With 6D data each row's orientation adds its residuals
//! after the point's (`orientation`).

use super::accumulate::Gather;
use super::{Problem, ResidualSummary, Residuals};
use crate::calib::kinematics::{rot_x, rot_y, rot_z};
use crate::calib::rigid::fit_rigid;
use nalgebra::{Matrix3, Vector3};

/// Names of the six frame variables (positions objective), in their order.
pub const FRAME_NAMES: [&str; 6] = [
    "frame_x", "frame_y", "frame_z", "frame_rx", "frame_ry", "frame_rz",
];

/// The reference frame of the positions objective: `R0`, `t0`, and `v_i = R0 m_i + t0`.
#[derive(Debug, Clone)]
pub(super) struct FrameRef {
    pub(super) r0: Matrix3<f64>,
    t0: Vector3<f64>,
    v: Vec<Vector3<f64>>,
}

impl FrameRef {
    /// The frame of the best rigid fit of the measured points `meas` onto the model's `pts`;
    /// where there is none, `fallback`'s frame, else the identity.
    fn fit(
        meas: &[Vector3<f64>],
        pts: &[Vector3<f64>],
        fallback: impl FnOnce() -> Option<(Matrix3<f64>, Vector3<f64>)>,
    ) -> Self {
        let fit = fit_rigid(meas, pts).ok();
        let (r0, t0) = match fit {
            Some(t) => (t.rotation_matrix(), t.translation_vector()),
            None => match fallback() {
                Some(f) => f,
                None => (Matrix3::identity(), Vector3::zeros()),
            },
        };
        let v = meas.iter().map(|m| r0 * m + t0).collect();
        FrameRef { r0, t0, v }
    }
}

/// `Rz(rz) Ry(ry) Rx(rx)`.
fn small_rotation(a: &[f64]) -> Matrix3<f64> {
    rot_z(a[2]) * rot_y(a[1]) * rot_x(a[0])
}

/// Angles `(rx, ry, rz)` with `R = Rz(rz) Ry(ry) Rx(rx)`.
pub fn rotation_angles(r: &Matrix3<f64>) -> [f64; 3] {
    let ry = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    [r[(2, 1)].atan2(r[(2, 2)]), ry, r[(1, 0)].atan2(r[(0, 0)])]
}

impl Problem {
    /// The positions objective's residuals, the frame referenced by a rigid fit at the nominal
    /// robot (3D problems only).
    pub(super) fn position_residuals_at_nominal(&mut self) -> Residuals {
        let x = vec![0.0; self.selection.len() + 6];
        self.forward(&x, false);
        let frame = FrameRef::fit(self.measured_points(), &self.pts, || None);
        Residuals::Positions {
            frame,
            profile: false,
        }
    }

    /// Positions objective: re-references the frame at the best rigid fit for the errors in `x`
    /// (with the frame variables of `x` applied first) and returns `x` with them zeroed.
    pub fn reframe(&mut self, x: &[f64]) -> Vec<f64> {
        let mut out = x.to_vec();
        if !matches!(self.residuals, Residuals::Positions { .. }) {
            return out;
        }
        self.forward(x, false);
        let fresh = FrameRef::fit(self.measured_points(), &self.pts, || self.frame_at(x));
        if let Residuals::Positions { frame, .. } = &mut self.residuals {
            *frame = fresh;
        }
        self.last_normal = None;
        for v in out.iter_mut().skip(self.selection.len()) {
            *v = 0.0;
        }
        out
    }

    /// Positions objective: the device frame `(R, t)` at `x`, mapping measured points to the
    /// robot's base frame.
    pub fn frame_at(&self, x: &[f64]) -> Option<(Matrix3<f64>, Vector3<f64>)> {
        let Residuals::Positions { frame: f, .. } = &self.residuals else {
            return None;
        };
        let m = self.selection.len();
        let rdt = small_rotation(&x[m + 3..m + 6]).transpose();
        let dt = Vector3::new(x[m], x[m + 1], x[m + 2]);
        Some((rdt * f.r0, rdt * (f.t0 - dt)))
    }

    /// Positions objective: let `cost` take the best rigid frame for the given errors.
    pub fn set_profile_frame(&mut self, on: bool) {
        if let Residuals::Positions { profile, .. } = &mut self.residuals {
            *profile = on;
        }
    }

    /// Positions cost with the best rigid frame for the current points.
    pub(super) fn profiled_cost(&self) -> f64 {
        let meas = self.measured_points();
        match fit_rigid(meas, &self.pts) {
            Ok(t) => {
                let (r, tv) = (t.rotation_matrix(), t.translation_vector());
                let wt = self.meas.noise.orientation_weight();
                let id = Matrix3::identity();
                let ori: f64 = (0..self.pts.len())
                    .filter_map(|i| self.orientation_error(i, &r, &id))
                    .map(|w| (w * wt).norm_squared())
                    .sum();
                0.5 * (meas
                    .iter()
                    .zip(&self.pts)
                    .map(|(m, p)| (p - (r * m + tv)).norm_squared())
                    .sum::<f64>()
                    + ori)
            }
            Err(_) => f64::NAN,
        }
    }

    /// `sum |r_i|^2` over the points `lo..hi`, gathering their three rows of `[J r]` each.
    pub(super) fn position_rows(
        &self,
        f: &FrameRef,
        x: &[f64],
        (lo, hi): (usize, usize),
        gather: &mut Option<Gather>,
    ) -> f64 {
        let m = self.selection.len();
        let a = &x[m + 3..m + 6];
        let (rx, ry, rz) = (rot_x(a[0]), rot_y(a[1]), rot_z(a[2]));
        let (rzy, rd) = (rz * ry, rz * ry * rx);
        let dt = Vector3::new(x[m], x[m + 1], x[m + 2]);
        let mut cost = 0.0;
        for i in lo..hi {
            let p1 = rx * self.pts[i];
            let p2 = ry * p1;
            let p3 = rz * p2;
            let r = p3 + dt - f.v[i];
            cost += r.norm_squared();
            if let Some(g) = gather.as_mut() {
                // d(Rd p)/d(rx, ry, rz), and Rd times each error column of dp/de.
                let dr = [
                    rzy * Vector3::x().cross(&p1),
                    rz * Vector3::y().cross(&p2),
                    Vector3::z().cross(&p3),
                ];
                let ji = &self.jac[i * 3 * m..(i + 1) * 3 * m];
                let row0 = g.rows;
                for k in 0..3 {
                    let row = g.row(row0 + k);
                    let (r0, r1, r2) = (rd[(k, 0)], rd[(k, 1)], rd[(k, 2)]);
                    for c in 0..m {
                        row[c] = r0 * ji[c] + r1 * ji[m + c] + r2 * ji[2 * m + c];
                    }
                    for c in 0..3 {
                        row[m + c] = if c == k { 1.0 } else { 0.0 };
                        row[m + 3 + c] = dr[c][k];
                    }
                    row[m + 6] = r[k];
                }
                g.advance(3);
            }
            cost += self.orientation_rows(f, i, (a, &rd), gather);
        }
        cost
    }

    /// Every point's residual `r_i` (x, y, z) at the current points and the frame in `x`.
    pub(super) fn position_residuals(&self, f: &FrameRef, x: &[f64], out: &mut Vec<f64>) {
        let m = self.selection.len();
        let rd = small_rotation(&x[m + 3..m + 6]);
        let dt = Vector3::new(x[m], x[m + 1], x[m + 2]);
        for (p, v) in self.pts.iter().zip(&f.v) {
            let d = rd * p + dt - v;
            out.extend_from_slice(&[d.x, d.y, d.z]);
        }
        let wt = self.meas.noise.orientation_weight();
        for i in 0..self.pts.len() {
            if let Some(w) = self.orientation_error(i, &f.r0, &rd) {
                out.extend_from_slice((w * wt).as_slice());
            }
        }
    }

    /// 6D data: RMS and largest orientation error (rad) of the rows with a measured
    /// orientation at `x`, `None` without any (or outside the positions objective).
    pub fn orientation_summary(&mut self, x: &[f64]) -> Option<(f64, f64)> {
        if !self.meas.has_rotations() {
            return None;
        }
        let Residuals::Positions { frame, .. } = &self.residuals else {
            return None;
        };
        let frame = frame.clone();
        self.forward(x, false);
        let m = self.selection.len();
        let a = self.orientation_angles(&frame, &small_rotation(&x[m + 3..m + 6]));
        let ss: f64 = a.iter().map(|v| v * v).sum();
        let max = a.iter().fold(0.0f64, |m, v| m.max(*v));
        Some(((ss / a.len().max(1) as f64).sqrt(), max))
    }

    /// RMS and largest of the points' distances `|r_i|` at `x`, and each point's.
    pub(super) fn position_summary(&mut self, x: &[f64]) -> ResidualSummary {
        let n = self.meas.points();
        let r = self.residuals(x);
        let per_point: Vec<f64> = r[..3 * n]
            .chunks_exact(3)
            .map(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt())
            .collect();
        let ss: f64 = per_point.iter().map(|v| v * v).sum();
        ResidualSummary {
            rms: (ss / n.max(1) as f64).sqrt(),
            max_abs: per_point.iter().fold(0.0, |m, v| m.max(*v)),
            per_point,
        }
    }
}
