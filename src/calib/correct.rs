//! Target correction for controllers whose parameters cannot be changed (§1).
//!
//! The controller moves the joints to what it is told; the real robot is the calibrated model
//! `f_cal`. For a Cartesian target `x` (base frame, mm; optionally an orientation) the joints to
//! command are the solution of `f_cal(q) = x` nearest the nominal solution `f_nom(q0) = x`; for a
//! joint target `q_t` they solve `f_cal(q) = f_nom(q_t)` (position and, on six or more axes,
//! orientation), so the real robot goes where the nominal controller believes `q_t` goes.
//!
//! Inverse kinematics is damped least squares (Levenberg-Marquardt) on the analytic Jacobian:
//! rows `z_{i-1} x (p - o_{i-1})` for position and `w z_{i-1}` for orientation, where the
//! orientation error is the rotation vector `w log(R_target R^T)` (base frame) and
//! `w` (mm per rad) weighs it against millimetres. Step `dq = J^T (J J^T + mu I)^-1 e`, accepted
//! when the error shrinks (mu / 10), else retried with 10 mu. Orientations are `rx, ry, rz` in
//! degrees with `R = Rz(rz) Ry(ry) Rx(rx)`, as the tool of eq. (3.3).
//! Not converging is reported (`converged`, the residual errors), not an error.

use super::kinematics::{
    Frames, Geometry, ParamKind, frames_into, point_jacobian, rot_x, rot_y, rot_z,
};
use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};
use serde::Serialize;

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

fn rpy_matrix(r: [f64; 3]) -> Matrix3<f64> {
    rot_z(r[2]) * rot_y(r[1]) * rot_x(r[0])
}

/// `rx, ry, rz` (radians) of `R = Rz(rz) Ry(ry) Rx(rx)`.
fn matrix_rpy(r: &Matrix3<f64>) -> [f64; 3] {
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
    ) -> Result<Self, String> {
        let ok = |v: f64| v.is_finite() && v > 0.0;
        if max_iterations == 0 || !ok(position_tol_mm) || !ok(orientation_tol_rad) {
            return Err("need max_iterations >= 1 and positive, finite tolerances".into());
        }
        Ok(IkSettings {
            max_iterations,
            position_tol_mm,
            orientation_tol_rad,
            ..Default::default()
        })
    }
}

/// A refusal of correction input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CorrectError {
    #[error("{what} has {got} joint values but the robot has {expected} joints")]
    Joints {
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("{0} contains a value that is not a finite number")]
    NonFinite(&'static str),
}

/// The joints to command and how well the calibrated model then meets the target.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Correction {
    /// Joint values to command to the nominal controller, degrees.
    pub q_deg: Vec<f64>,
    /// The nominal controller's joints for the same target (the seed for joint targets), degrees.
    pub nominal_q_deg: Vec<f64>,
    /// `|f_cal(q) - target|`, mm.
    pub position_error_mm: f64,
    /// Angle of `R_target R_cal(q)^T`, degrees, when an orientation was asked for.
    pub orientation_error_deg: Option<f64>,
    pub iterations: usize,
    pub converged: bool,
    /// Where the nominal controller thinks `q_deg` goes: the Cartesian target to send instead.
    pub nominal_position: [f64; 3],
    pub nominal_rpy_deg: [f64; 3],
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
fn rotation_vector(m: &Matrix3<f64>) -> Vector3<f64> {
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

fn jacobian(f: &Frames, n: usize, rows: usize, w: f64) -> DMatrix<f64> {
    let sel: Vec<usize> = (0..n).map(|i| ParamKind::Theta(i).index(n)).collect();
    let mut jp = vec![0.0; 3 * n];
    point_jacobian(f, n, &sel, &mut jp);
    DMatrix::from_fn(rows, n, |r, c| match r {
        0..=2 => jp[r * n + c],
        _ => w * f.rots[c][(r - 3, 2)],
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
        let j = jacobian(&f, n, e.len(), w);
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

fn check_q(what: &'static str, q: &[f64], n: usize) -> Result<Vec<f64>, CorrectError> {
    if q.len() != n {
        return Err(CorrectError::Joints {
            what,
            got: q.len(),
            expected: n,
        });
    }
    if !q.iter().all(|v| v.is_finite()) {
        return Err(CorrectError::NonFinite(what));
    }
    Ok(q.iter().map(|v| v.to_radians()).collect())
}

/// Joints to command so the real (calibrated) robot reaches a Cartesian `target`; `seed_deg` picks
/// the solution branch (e.g. the joints the nominal controller uses for the target).
pub fn correct_cartesian(
    nominal: &Geometry,
    calibrated: &Geometry,
    target: &Target,
    seed_deg: &[f64],
    s: &IkSettings,
) -> Result<Correction, CorrectError> {
    let seed = check_q("the seed", seed_deg, nominal.joints)?;
    let finite = target.position.iter().all(|v| v.is_finite())
        && target
            .orientation
            .is_none_or(|r| r.iter().all(|v| v.is_finite()));
    if !finite {
        return Err(CorrectError::NonFinite("the target"));
    }
    let q_nom = solve_ik(nominal, target, &seed, s).q;
    let out = solve_ik(calibrated, target, &q_nom, s);
    Ok(correction(nominal, out, &q_nom))
}

/// Joints to command so the real (calibrated) robot reaches where the nominal model puts
/// `q_target_deg`: the full pose on six or more axes, the position otherwise.
pub fn correct_joints(
    nominal: &Geometry,
    calibrated: &Geometry,
    q_target_deg: &[f64],
    s: &IkSettings,
) -> Result<Correction, CorrectError> {
    let q_t = check_q("the joint target", q_target_deg, nominal.joints)?;
    let (r, p) = super::kinematics::tool_pose(nominal, &q_t);
    let target = Target {
        position: p,
        orientation: (nominal.joints >= 6).then_some(r),
    };
    let out = solve_ik(calibrated, &target, &q_t, s);
    Ok(correction(nominal, out, &q_t))
}

fn correction(nominal: &Geometry, out: IkOutcome, q_nom: &[f64]) -> Correction {
    let (r, p) = super::kinematics::tool_pose(nominal, &out.q);
    let deg = |v: &[f64]| v.iter().map(|x| x.to_degrees()).collect();
    Correction {
        q_deg: deg(&out.q),
        nominal_q_deg: deg(q_nom),
        position_error_mm: out.position_error,
        orientation_error_deg: out.orientation_error.map(f64::to_degrees),
        iterations: out.iterations,
        converged: out.converged,
        nominal_position: [p.x, p.y, p.z],
        nominal_rpy_deg: matrix_rpy(&r).map(f64::to_degrees),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::kinematics::{tool_point, tool_pose};
    use crate::calib::robots::find_preset;
    use rand::{Rng, SeedableRng};

    /// HP20D nominal and the "real" robot: nominal plus Table 4.1's 3DCAL deltas.
    fn hp20d() -> (Geometry, Geometry) {
        let nominal = find_preset("HP20D").unwrap().geometry();
        let mut real = nominal.clone();
        let deg = |v: f64| v.to_radians();
        for (k, d) in [
            (ParamKind::A(0), -0.099),
            (ParamKind::A(1), 0.971),
            (ParamKind::A(2), 0.071),
            (ParamKind::D(3), -0.034),
            (ParamKind::Theta(1), deg(0.135)),
            (ParamKind::Theta(2), deg(1.001)),
            (ParamKind::Theta(3), deg(-0.156)),
            (ParamKind::Theta(4), deg(0.614)),
            (ParamKind::ToolX, -2.503),
            (ParamKind::ToolY, -0.327),
            (ParamKind::ToolZ, 0.536),
        ] {
            real.values[k.index(6)] += d;
        }
        (nominal, real)
    }

    /// Joint targets (degrees) away from the wrist singularity (|q5| >= 20 deg).
    fn targets(count: usize) -> Vec<Vec<f64>> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        (0..count)
            .map(|_| {
                let sign = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
                vec![
                    rng.gen_range(-80.0..80.0),
                    rng.gen_range(-30.0..45.0),
                    rng.gen_range(-45.0..45.0),
                    rng.gen_range(-120.0..120.0),
                    sign * rng.gen_range(20.0..80.0),
                    rng.gen_range(-170.0..170.0),
                ]
            })
            .collect()
    }

    fn rad(q: &[f64]) -> Vec<f64> {
        q.iter().map(|v| v.to_radians()).collect()
    }

    #[test]
    fn corrected_joint_targets_bring_the_real_robot_onto_the_nominal_pose() {
        let (nominal, real) = hp20d();
        for q_t in targets(20) {
            let c = correct_joints(&nominal, &real, &q_t, &IkSettings::default()).unwrap();
            let (r_want, p_want) = tool_pose(&nominal, &rad(&q_t));
            let (r_got, p_got) = tool_pose(&real, &rad(&c.q_deg));
            let uncorrected = (tool_point(&real, &rad(&q_t)) - p_want).norm();
            let miss = (p_got - p_want).norm();
            assert!(c.converged && miss < 0.05, "miss {miss} mm at {q_t:?}");
            assert!(
                miss < 1e-6,
                "noise-free data should meet the target: {miss} mm"
            );
            let dr = (r_got - r_want).abs().max();
            assert!(
                dr < 1e-9,
                "orientation {dr} {:?} {c:?}",
                r_got * r_want.transpose()
            );
            assert!(
                uncorrected > 1.0,
                "the real robot misses by {uncorrected} mm uncorrected"
            );
        }
    }

    #[test]
    fn corrected_cartesian_targets_bring_the_real_robot_onto_the_target() {
        let (nominal, real) = hp20d();
        for (k, q_t) in targets(20).into_iter().enumerate() {
            let (r, p) = tool_pose(&nominal, &rad(&q_t));
            let shift = Vector3::new(5.0, -3.0, 2.0);
            let orientation = (k % 2 == 0).then_some(r);
            let target = Target {
                position: p + shift,
                orientation,
            };
            let c =
                correct_cartesian(&nominal, &real, &target, &q_t, &IkSettings::default()).unwrap();
            let miss = (tool_point(&real, &rad(&c.q_deg)) - target.position).norm();
            assert!(c.converged && miss < 1e-6, "miss {miss} mm");
            assert_eq!(c.orientation_error_deg.is_some(), orientation.is_some());
            let nom = tool_point(&nominal, &rad(&c.nominal_q_deg));
            assert!(
                (nom - target.position).norm() < 1e-6,
                "nominal IK solves the target"
            );
        }
    }

    #[test]
    fn a_perfect_robot_needs_no_correction_and_bad_input_is_refused() {
        let (nominal, _) = hp20d();
        let q_t = [10.0, 20.0, -5.0, 30.0, 40.0, 50.0];
        let c = correct_joints(&nominal, &nominal, &q_t, &IkSettings::default()).unwrap();
        assert!(c.q_deg.iter().zip(&q_t).all(|(a, b)| (a - b).abs() < 1e-9));
        assert_eq!(c.iterations, 0);
        let (r, p) = tool_pose(&nominal, &rad(&q_t));
        assert!((Vector3::from(c.nominal_position) - p).norm() < 1e-9);
        let back = Target::from_xyz_rpy_deg(c.nominal_position, Some(c.nominal_rpy_deg));
        assert!((back.orientation.unwrap() - r).abs().max() < 1e-12);
        assert!(correct_joints(&nominal, &nominal, &q_t[..5], &IkSettings::default()).is_err());
        let bad = Target::from_xyz_rpy_deg([f64::NAN, 0.0, 0.0], None);
        assert!(correct_cartesian(&nominal, &nominal, &bad, &q_t, &IkSettings::default()).is_err());
        let small = rot_x(1e-9) * rot_y(-2e-9);
        assert!((rotation_vector(&small) - Vector3::new(1e-9, -2e-9, 0.0)).norm() < 1e-17);
        let big = rot_z(2.5);
        assert!((rotation_vector(&big) - Vector3::new(0.0, 0.0, 2.5)).norm() < 1e-12);
        assert!(IkSettings::new(0, 1e-9, 1e-9).is_err() && IkSettings::new(5, 1e-9, 1e-9).is_ok());
    }
}
