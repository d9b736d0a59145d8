//! Orientation residuals of 6D data in the positions objective.
//!
//! A row with a measured tool frame `R_m` (device frame) adds three residuals, the rotation
//! vector of the frame error in base coordinates,
//! `w_i = log(Rd R_i (R0 R_m)^T)`, `R_i = R_n Rz(rz) Ry(ry) Rx(rx)` the model's tool frame and
//! `Rd`, `R0` the device frame's correction and reference (`positions`): zero when the model
//! frame, carried into the device, is the measured one, and `|w_i|` the angle between them
//! (the same as `log(R_m^T ...)`'s, in another frame). A left perturbation `dR = [d]x R` of the
//! model or of `Rd` moves `w` by `Jl^-1(w) d`, with
//! `Jl^-1(w) = I - [w]x / 2 + (1/t^2 - (1 + cos t) / (2 t sin t)) [w]x^2`, `t = |w|` (SO(3)'s
//! inverse left Jacobian), so the rows are `Jl^-1(w) Rd dw/de` for the errors (the kinematics'
//! `rotation_jacobian`), zero for `dt`, and `Jl^-1(w) (Rz Ry e_x, Rz e_y, e_z)` for `Rd`'s
//! angles.
//!
//! Weights: position residuals divided by their noise `sigma_p` (mm), orientation residuals by
//! theirs `sigma_o` (rad), the whole multiplied by `sigma_p` so the cost stays in mm^2 and
//! position-only fits are unchanged: a position row has weight 1, an orientation row
//! `sigma_p / sigma_o` (mm per rad). The minimiser, and standard errors from the residual
//! variance, are those of the plain weighting.

use super::Problem;
use super::accumulate::Gather;
use super::positions::FrameRef;
use crate::calib::kinematics::{rot_y, rot_z};
use nalgebra::{Matrix3, Rotation3, Vector3};

/// Stated measurement noise: positions in mm, orientations in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Noise {
    pub position_mm: f64,
    pub orientation_rad: f64,
}

/// Default noise of 6D data: 0.02 mm and 0.01 degrees.
pub const DEFAULT_NOISE: Noise = Noise {
    position_mm: 0.02,
    orientation_rad: 0.01 * std::f64::consts::PI / 180.0,
};

impl Default for Noise {
    fn default() -> Self {
        DEFAULT_NOISE
    }
}

impl Noise {
    /// The weight of an orientation residual (rad) against a position residual (mm).
    pub fn orientation_weight(&self) -> f64 {
        self.position_mm / self.orientation_rad
    }
}

/// `log(r)`, the rotation vector of a rotation matrix: from its skew part
/// `v = sin(t) u` and `cos(t) = (tr r - 1) / 2` (exact and smooth at small angles), near a half
/// turn from nalgebra's axis.
pub fn rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    let v = 0.5
        * Vector3::new(
            r[(2, 1)] - r[(1, 2)],
            r[(0, 2)] - r[(2, 0)],
            r[(1, 0)] - r[(0, 1)],
        );
    let (s, c) = (v.norm(), (0.5 * (r.trace() - 1.0)).clamp(-1.0, 1.0));
    let t = s.atan2(c);
    if t > 3.0 {
        let rot = Rotation3::from_matrix_unchecked(*r);
        return rot
            .axis()
            .map_or_else(Vector3::zeros, |a| a.into_inner() * t);
    }
    if s < 1e-12 {
        return v;
    }
    v * (t / s)
}

/// SO(3)'s inverse left Jacobian at `w`.
fn inverse_left_jacobian(w: &Vector3<f64>) -> Matrix3<f64> {
    let t = w.norm();
    let k = w.cross_matrix();
    let c = if t < 1e-4 {
        1.0 / 12.0 + t * t / 720.0
    } else {
        1.0 / (t * t) - (1.0 + t.cos()) / (2.0 * t * t.sin())
    };
    Matrix3::identity() - 0.5 * k + c * k * k
}

impl Problem {
    /// The model rotation of row `i` carried into the device frame against its measured one:
    /// `w_i` (rad), `None` for a row without a measured orientation.
    pub(super) fn orientation_error(
        &self,
        i: usize,
        r0: &Matrix3<f64>,
        rd: &Matrix3<f64>,
    ) -> Option<Vector3<f64>> {
        let m = self.meas.rotation[i].as_ref()?;
        Some(rotation_vector(&(rd * self.rots[i] * (r0 * m).transpose())))
    }

    /// Row `i`'s weighted orientation residuals: adds them to the gathered rows (when `gather`)
    /// and returns their sum of squares (0 without a measured orientation).
    pub(super) fn orientation_rows(
        &self,
        f: &FrameRef,
        i: usize,
        (a, rd): (&[f64], &Matrix3<f64>),
        gather: &mut Option<Gather>,
    ) -> f64 {
        let Some(w) = self.orientation_error(i, &f.r0, rd) else {
            return 0.0;
        };
        let wt = self.meas.noise.orientation_weight();
        let r = w * wt;
        if let Some(g) = gather.as_mut() {
            let m = self.selection.len();
            let jl = inverse_left_jacobian(&w) * wt;
            let (rz, rzy) = (rot_z(a[2]), rot_z(a[2]) * rot_y(a[1]));
            let frame = [rzy * Vector3::x(), rz * Vector3::y(), Vector3::z()].map(|v| jl * v);
            let left = jl * rd;
            let ji = &self.rjac[i * 3 * m..(i + 1) * 3 * m];
            let row0 = g.rows;
            for k in 0..3 {
                let row = g.row(row0 + k);
                let (l0, l1, l2) = (left[(k, 0)], left[(k, 1)], left[(k, 2)]);
                for c in 0..m {
                    row[c] = l0 * ji[c] + l1 * ji[m + c] + l2 * ji[2 * m + c];
                }
                for c in 0..3 {
                    row[m + c] = 0.0;
                    row[m + 3 + c] = frame[c][k];
                }
                row[m + 6] = r[k];
            }
            g.advance(3);
        }
        r.norm_squared()
    }

    /// Every measured orientation's error angle `|w_i|` (rad) at the current model rotations
    /// and the frame in `x`, in row order (rows without one are skipped).
    pub(super) fn orientation_angles(&self, f: &FrameRef, rd: &Matrix3<f64>) -> Vec<f64> {
        (0..self.meas.points())
            .filter_map(|i| self.orientation_error(i, &f.r0, rd).map(|w| w.norm()))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::super::{Measurements, Objective, Problem};
    use crate::calib::kinematics::{
        Frames, ParamKind, frames_with, rot_x, rot_y, rot_z, tool_rotation,
    };
    use crate::calib::robots::find_preset;
    use nalgebra::Vector3;

    /// A 6D problem on the HP20D: the points and tool frames of a perturbed robot, measured in
    /// a rotated device frame, every third row without an orientation.
    fn six_d() -> Problem {
        let robot = find_preset("HP20D").unwrap();
        let geo = robot.geometry();
        let n = 12;
        let q: Vec<f64> = (0..n * 6)
            .map(|k| ((k * 7 + (k / 6) * 3) % 11) as f64 * 0.2 - 1.0)
            .collect();
        let kinds = [
            ParamKind::Theta(1),
            ParamKind::Alpha(2),
            ParamKind::A(1),
            ParamKind::ToolX,
            ParamKind::ToolRx,
            ParamKind::ToolRy,
            ParamKind::ToolRz,
            ParamKind::Compliance(1),
            ParamKind::Harmonic {
                joint: 2,
                order: 1,
                cos: true,
            },
        ];
        let sel: Vec<usize> = kinds.iter().map(|k| k.index(6)).collect();
        let mut truth = geo.clone();
        for (k, &s) in sel.iter().enumerate() {
            truth.values[s] += truth_error(k);
        }
        let (r, t) = (
            rot_z(0.4) * rot_y(-0.2) * rot_x(0.1),
            Vector3::new(900.0, 20.0, -40.0),
        );
        let (mut xyz, mut rots) = (Vec::new(), Vec::new());
        let mut f = Frames::with_joints(6);
        for i in 0..n {
            // The problem takes the torques on the nominal geometry.
            let mut tau = [0.0; 6];
            geo.torques(&q[i * 6..i * 6 + 6], &mut tau);
            frames_with(&truth, &q[i * 6..i * 6 + 6], Some(&tau), 0, &mut f);
            let m = r.transpose() * (f.point - t);
            xyz.extend_from_slice(&[m.x, m.y, m.z]);
            let rt = tool_rotation(&f, 6, &truth.tool());
            rots.push((i % 3 != 2).then(|| r.transpose() * rt));
        }
        let meas = Measurements::three_d(6, q, xyz).with_rotations(rots);
        Problem::new(geo, sel, meas).with_objective(Objective::Positions)
    }

    /// The true error of the `k`-th selected term (rad, mm; rad per N m for the compliance).
    fn truth_error(k: usize) -> f64 {
        if k == 7 {
            2e-6
        } else {
            5e-4 * (k as f64 + 1.0)
        }
    }

    #[test]
    fn the_6d_gradient_matches_finite_differences() {
        let mut p = six_d();
        assert_eq!(p.residual_count(), 3 * 12 + 3 * 8);
        let dim = p.dim();
        let mut x: Vec<f64> = (0..dim).map(|k| 1e-4 * (k as f64 % 5.0 - 2.0)).collect();
        x[dim - 6..dim - 3].copy_from_slice(&[0.03, -0.02, 0.05]);
        let (mut jtj, mut jtr) = (vec![0.0; dim * dim], vec![0.0; dim]);
        let c0 = p.normal(&x, &mut jtj, &mut jtr);
        assert!((c0 - p.cost(&x)).abs() < 1e-12 * (1.0 + c0));
        assert!(c0 < 1e4, "cost {c0}");
        let r = p.residuals(&x);
        assert!((0.5 * r.iter().map(|v| v * v).sum::<f64>() - c0).abs() < 1e-9 * (1.0 + c0));
        for k in 0..dim {
            let h = 1e-6;
            let (mut xp, mut xm) = (x.clone(), x.clone());
            xp[k] += h;
            xm[k] -= h;
            let fd = (p.cost(&xp) - p.cost(&xm)) / (2.0 * h);
            // Central differences of a quadratic-like cost: exact up to the cost's rounding.
            let rounding = 1e-15 * c0 / h;
            assert!(
                (fd - jtr[k]).abs() < 1e-5 * (1.0 + jtr[k].abs()) + rounding,
                "gradient {k}: {fd} vs {}",
                jtr[k]
            );
        }
    }

    #[test]
    fn the_true_errors_leave_no_orientation_residual() {
        let mut p = six_d();
        let m = p.selection().len();
        let mut x: Vec<f64> = (0..m).map(truth_error).collect();
        x.extend_from_slice(&[0.0; 6]);
        let x = p.reframe(&x);
        assert!(p.cost(&x) < 1e-16, "cost {}", p.cost(&x));
        let (rms, max) = p.orientation_summary(&x).unwrap();
        assert!(rms < 1e-9 && max < 1e-9, "{rms} {max}");
        // Nominal (no errors): the tool angles' errors show as orientation error.
        let (rms0, _) = p.orientation_summary(&vec![0.0; m + 6]).unwrap();
        assert!(rms0 > 1e-3, "{rms0}");
        assert_eq!(p.summary(&x).per_point.len(), 12);
    }
}
