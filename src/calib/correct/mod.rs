//! Target correction for controllers whose parameters cannot be changed (§1).
//!
//! The controller moves the joints to what it is told; the real robot is the calibrated model
//! `f_cal`. For a Cartesian target `x` (base frame, mm; optionally an orientation) the joints to
//! command are the solution of `f_cal(q) = x` nearest the nominal solution `f_nom(q0) = x`; for a
//! joint target `q_t` they solve `f_cal(q) = f_nom(q_t)` (position and, on six or more axes,
//! orientation), so the real robot goes where the nominal controller believes `q_t` goes.
//!
//! Inverse kinematics (`ik`) is damped least squares on the analytic Jacobian.

pub mod ik;

pub use ik::{IkOutcome, IkSettings, Target, solve_ik};

use super::kinematics::{Geometry, tool_pose};
use ik::matrix_rpy;
use serde::{Deserialize, Serialize};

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

/// The joints to command and how well the calibrated model then meets the target
/// (`CorrectionRow` in the API document).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[schema(as = CorrectionRow)]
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
    let (r, p) = tool_pose(nominal, &q_t);
    let target = Target {
        position: p,
        orientation: (nominal.joints >= 6).then_some(r),
    };
    let out = solve_ik(calibrated, &target, &q_t, s);
    Ok(correction(nominal, out, &q_t))
}

fn correction(nominal: &Geometry, out: IkOutcome, q_nom: &[f64]) -> Correction {
    let (r, p) = tool_pose(nominal, &out.q);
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
    use super::ik::rotation_vector;
    use super::*;
    use crate::calib::kinematics::{rot_x, rot_y, rot_z, tool_point};
    use crate::calib::robots::find_preset;
    use nalgebra::Vector3;
    use rand::{Rng, SeedableRng};

    /// HP20D nominal and the "real" robot: nominal plus Table 4.1's 3DCAL deltas.
    fn hp20d() -> (Geometry, Geometry) {
        let robot = find_preset("HP20D").unwrap();
        let real = crate::calib::synth::reference_truth(&robot).unwrap();
        (robot.geometry(), real)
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

    /// HP20D's nominal model, the "real" robot's geometry (Table 4.1's deltas) under a 15 kg
    /// payload, and the same with compliance and harmonics: the whole model.
    fn with_joint_errors() -> (Geometry, Geometry, Geometry) {
        let (nominal, real) = hp20d();
        let masses = crate::calib::kinematics::MassModel {
            payload: Some((15.0, Vector3::new(0.0, 0.0, 100.0))),
            ..Default::default()
        };
        let geometric = real.with_masses(masses);
        let mut whole = geometric.clone();
        let terms = [
            ("c2", 1.0),
            ("c3", -0.8),
            ("h1_s1", 0.02),
            ("h2_c1", -0.015),
            ("h3_s2", 0.01),
        ];
        for (name, v) in terms {
            let k = crate::calib::kinematics::ParamKind::parse(name, 6).unwrap();
            whole.values[k.index(6)] = k.from_user(v);
        }
        assert!(whole.has_joint_errors() && !geometric.has_joint_errors());
        (nominal, geometric, whole)
    }

    #[test]
    fn corrections_bring_the_whole_models_point_onto_the_target() {
        let (nominal, geometric, whole) = with_joint_errors();
        let s = IkSettings::default();
        let mut worst_iterations = 0;
        for (k, q_t) in targets(20).into_iter().enumerate() {
            let c = correct_joints(&nominal, &whole, &q_t, &s).unwrap();
            let (r_want, p_want) = tool_pose(&nominal, &rad(&q_t));
            let (r_got, p_got) = tool_pose(&whole, &rad(&c.q_deg));
            let miss = (p_got - p_want).norm();
            assert!(
                c.converged && miss <= s.position_tol_mm,
                "miss {miss} mm {c:?}"
            );
            assert!((r_got - r_want).abs().max() < 1e-9, "orientation");
            worst_iterations = worst_iterations.max(c.iterations);
            // Corrected for the geometry alone, the whole model would miss: the terms count.
            let g = correct_joints(&nominal, &geometric, &q_t, &s).unwrap();
            let geo_miss = (tool_point(&whole, &rad(&g.q_deg)) - p_want).norm();
            assert!(
                geo_miss > 0.1,
                "geometry-only correction misses by {geo_miss} mm"
            );
            let target = Target {
                position: p_want + Vector3::new(-4.0, 2.0, 3.0),
                orientation: (k % 2 == 0).then_some(r_want),
            };
            let c = correct_cartesian(&nominal, &whole, &target, &q_t, &s).unwrap();
            let miss = (tool_point(&whole, &rad(&c.q_deg)) - target.position).norm();
            assert!(c.converged && miss <= s.position_tol_mm, "miss {miss} mm");
        }
        assert!(worst_iterations < 50, "{worst_iterations} iterations");
    }

    #[test]
    fn the_ik_jacobian_carries_the_harmonics_rate() {
        let (_, _, whole) = with_joint_errors();
        let q = rad(&[20.0, 30.0, -15.0, 40.0, 35.0, 10.0]);
        let rate = ik::joint_rates(&whole, &q);
        let h = 1e-7;
        for i in [0, 1, 2] {
            let theta = |q: &[f64]| {
                let hi = &whole.harmonics()[8 * i..8 * i + 8];
                q[i] + hi
                    .chunks_exact(2)
                    .enumerate()
                    .map(|(k, sc)| {
                        let (s, c) = ((k + 1) as f64 * q[i]).sin_cos();
                        sc[0] * s + sc[1] * c
                    })
                    .sum::<f64>()
            };
            let (mut up, mut down) = (q.clone(), q.clone());
            up[i] += h;
            down[i] -= h;
            let fd = (theta(&up) - theta(&down)) / (2.0 * h);
            assert!(
                (rate[i] - fd).abs() < 1e-8,
                "joint {i}: {} vs {fd}",
                rate[i]
            );
            assert!((rate[i] - 1.0).abs() > 1e-5, "joint {i} has harmonics");
        }
        assert_eq!(rate[5], 1.0);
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
