//! Inverse kinematics by damped least squares (Levenberg-Marquardt) on the analytic Jacobian.
//!
//! Jacobian rows `z_{i-1} x (p - o_{i-1})` for position and `w z_{i-1}` for orientation (times
//! `dtheta_i/dq_i` when the model has pose-dependent joint errors: `joint_rates`), where
//! the orientation error is the rotation vector `w log(R_target R^T)` (base frame) and `w`
//! (mm per rad) weighs it against millimetres. Step `dq = J^T (J J^T + mu I)^-1 e`, accepted
//! when the error shrinks (then mu / 10), else retried with 10 mu. Orientations are `rx, ry, rz`
//! in degrees with `R = Rz(rz) Ry(ry) Rx(rx)`, as the tool of eq. (3.3).
//! Not converging is reported (`converged`, the residual errors), not an error.

use crate::calib::kinematics::{
    Frames, Geometry, MAX_HARMONICS, ParamKind, frames_into, point_jacobian, rot_x, rot_y, rot_z,
};
use crate::calib::{Error, refuse};
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};

/// A Cartesian target in the robot base frame (mm; orientation of the tool frame, optional).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    pub position: Vector3<f64>,
    pub orientation: Option<Matrix3<f64>>,
}

impl Target {
    /// From `x, y, z` in mm and optional `rx, ry, rz` in degrees (`R = Rz Ry Rx`).
    pub fn from_xyz_rpy_deg(xyz: [f64; 3], rpy_deg: Option<[f64; 3]>) -> Self {
        Target {
            position: Vector3::from(xyz),
            orientation: rpy_deg.map(|r| rpy_matrix(r.map(f64::to_radians))),
        }
    }
}

pub(crate) fn rpy_matrix(r: [f64; 3]) -> Matrix3<f64> {
    rot_z(r[2]) * rot_y(r[1]) * rot_x(r[0])
}

/// `rx, ry, rz` (radians) of `R = Rz(rz) Ry(ry) Rx(rx)`.
pub(crate) fn matrix_rpy(r: &Matrix3<f64>) -> [f64; 3] {
    let (roll, pitch, yaw) = Rotation3::from_matrix_unchecked(*r).euler_angles();
    [roll, pitch, yaw]
}

/// Inverse-kinematics tolerances.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkSettings {
    pub max_iterations: usize,
    pub position_tol_mm: f64,
    pub orientation_tol_rad: f64,
    /// Weight of orientation errors against position errors, mm per radian.
    pub orientation_weight: f64,
}

impl Default for IkSettings {
    fn default() -> Self {
        IkSettings {
            max_iterations: 200,
            position_tol_mm: 1e-10,
            orientation_tol_rad: 1e-12,
            orientation_weight: 1000.0,
        }
    }
}

impl IkSettings {
    /// Validated tolerances (positive, finite) and iteration cap (at least 1).
    pub fn new(
        max_iterations: usize,
        position_tol_mm: f64,
        orientation_tol_rad: f64,
    ) -> Result<Self, Error> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if max_iterations == 0 || !ok(position_tol_mm) || !ok(orientation_tol_rad) {
            return Err(refuse(
                "need max_iterations >= 1 and positive, finite tolerances",
            ));
        }
        Ok(IkSettings {
            max_iterations,
            position_tol_mm,
            orientation_tol_rad,
            ..Default::default()
        })
    }
}

/// Outcome of one inverse-kinematics solve (radians).
#[derive(Debug, Clone, PartialEq)]
pub struct IkOutcome {
    pub q: Vec<f64>,
    pub position_error: f64,
    pub orientation_error: Option<f64>,
    pub iterations: usize,
    pub converged: bool,
}

/// Error vector `[target - p; w log(R_t R^T)]` at `q`, with the frames left in `f`.
fn pose_error(geo: &Geometry, target: &Target, q: &[f64], w: f64, f: &mut Frames) -> DVector<f64> {
    frames_into(geo, q, f);
    let ep = target.position - f.point;
    match target.orientation {
        None => DVector::from_column_slice(ep.as_slice()),
        Some(rt) => {
            let t = geo.tool();
            let r = f.rots[geo.joints] * rpy_matrix([t.rx, t.ry, t.rz]);
            let er = rotation_vector(&(rt * r.transpose())) * w;
            DVector::from_column_slice(&[ep.x, ep.y, ep.z, er.x, er.y, er.z])
        }
    }
}

/// `log(m)` as a rotation vector, accurate for small angles too (where `acos` of the trace is not).
pub(crate) fn rotation_vector(m: &Matrix3<f64>) -> Vector3<f64> {
    let v = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    ) * 0.5;
    let (sin, cos) = (v.norm(), (m.trace() - 1.0) * 0.5);
    if cos <= 0.0 {
        Rotation3::from_matrix_unchecked(*m).scaled_axis()
    } else if sin == 0.0 {
        Vector3::zeros()
    } else {
        v * (sin.atan2(cos) / sin)
    }
}

/// `dtheta_i / dq_i` of the harmonics: `1 + sum_k k (s_ik cos(k q_i) - c_ik sin(k q_i))`. The
/// compliance's `c_i dtau_i/dq_j` is left out (a few thousandths of the column for 1 deg/kNm under
/// 200 N m): the step is then slightly off, and the iteration, whose residual is the whole
/// model's, still converges, a little more slowly.
pub(crate) fn joint_rates(geo: &Geometry, q: &[f64]) -> Vec<f64> {
    let h = geo.harmonics();
    (0..geo.joints)
        .map(|i| {
            let hi = &h[2 * MAX_HARMONICS * i..2 * MAX_HARMONICS * (i + 1)];
            1.0 + hi
                .chunks_exact(2)
                .enumerate()
                .map(|(k, sc)| {
                    let k = (k + 1) as f64;
                    let (s, c) = (k * q[i]).sin_cos();
                    k * (sc[0] * c - sc[1] * s)
                })
                .sum::<f64>()
        })
        .collect()
}

fn jacobian(geo: &Geometry, f: &Frames, rows: usize, w: f64) -> DMatrix<f64> {
    let n = geo.joints;
    let sel: Vec<usize> = (0..n).map(|i| ParamKind::Theta(i).index(n)).collect();
    let mut jp = vec![0.0; 3 * n];
    point_jacobian(f, n, &sel, &mut jp);
    let rate = joint_rates(geo, &f.q);
    DMatrix::from_fn(rows, n, |r, c| match r {
        0..=2 => jp[r * n + c] * rate[c],
        _ => w * f.rots[c][(r - 3, 2)] * rate[c],
    })
}

/// Solves `f(q) = target` on `geo` from `seed` (radians) by damped least squares.
pub fn solve_ik(geo: &Geometry, target: &Target, seed: &[f64], s: &IkSettings) -> IkOutcome {
    let n = geo.joints;
    let w = s.orientation_weight;
    let mut f = Frames::with_joints(n);
    let mut q = seed.to_vec();
    let mut e = pose_error(geo, target, &q, w, &mut f);
    let (mut mu, mut iterations, mut converged) = (1e-6, 0, false);
    while iterations < s.max_iterations {
        if done(&e, w, s) {
            converged = true;
            break;
        }
        iterations += 1;
        let j = jacobian(geo, &f, e.len(), w);
        let jjt = &j * j.transpose();
        let damp = mu * jjt.trace().max(1e-300) / e.len() as f64;
        let Some(chol) = (jjt + DMatrix::identity(e.len(), e.len()) * damp).cholesky() else {
            mu *= 10.0;
            continue;
        };
        let dq = j.transpose() * chol.solve(&e);
        let trial: Vec<f64> = q.iter().zip(dq.iter()).map(|(a, b)| a + b).collect();
        let mut ft = Frames::with_joints(n);
        let et = pose_error(geo, target, &trial, w, &mut ft);
        if et.norm() < e.norm() {
            (q, e, f, mu) = (trial, et, ft, (mu * 0.1).max(1e-15));
        } else {
            mu *= 10.0;
        }
    }
    converged |= done(&e, w, s);
    IkOutcome {
        position_error: e.rows(0, 3).norm(),
        orientation_error: target.orientation.map(|_| e.rows(3, 3).norm() / w),
        q,
        iterations,
        converged,
    }
}

fn done(e: &DVector<f64>, w: f64, s: &IkSettings) -> bool {
    let rot_ok = e.len() < 6 || e.rows(3, 3).norm() / w <= s.orientation_tol_rad;
    e.rows(0, 3).norm() <= s.position_tol_mm && rot_ok
}
