//! The alignment test of §4.1: a best rigid fit, then the misfit.
//!
//! The model's points `p_i` (robot base frame) are mapped into the measuring frame by the rigid
//! transform `(R, t)` minimising `sum |m_i - (R p_i + t)|^2` (no scale), `calib::rigid`'s
//! Kabsch/Horn fit: with the centroids `p_bar`, `m_bar` and
//! `H = sum (p_i - p_bar)(m_i - m_bar)^T = U S V^T`, `R = V diag(1, 1, det(V U^T)) U^T` (the last
//! sign rules out a reflection), `t = m_bar - R p_bar`.
//! The residual `e_i = m_i - (R p_i + t)` is expressed in the measuring frame; `dX, dY, dZ` of
//! Table 4.1 are `sqrt(mean_i e_{i,x}^2)` etc. in that frame (`axis_rms`), and `axis_rms_base`
//! gives the same with `R^T e_i`, along the robot's base axes. The position error of Table 4.3 is
//! `|e_i|`, summarised by `ErrorStats`.

use super::iso::{IsoComparison, iso_comparison};
use super::per_test::TestStats;
use super::{ErrorStats, Improvement, MetricsError, error_stats, improvement_percent, rms};
use crate::calib::kinematics::{Frames, Geometry, frames_into_target};
use crate::calib::rigid::{RigidTransform, fit_rigid};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The outcome of the alignment test for one model (mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = AlignmentDoc)]
pub struct Alignment {
    /// Maps model points (robot base frame) into the measuring frame.
    pub transform: RigidTransform,
    /// `dX, dY, dZ`: RMS of the residual's components in the measuring frame (Table 4.1).
    pub axis_rms: [f64; 3],
    /// The same along the robot's base axes (`R^T e_i`).
    pub axis_rms_base: [f64; 3],
    /// `sqrt(mean |e_i|^2)`.
    pub rms: f64,
    /// Position error `|e_i|` of each point, in input order.
    pub errors: Vec<f64>,
    /// Mean, min, max, spread, standard deviation of `errors` (Table 4.3).
    pub stats: ErrorStats,
}

/// Fits `computed` (robot base frame) onto `measured` and reports the misfit.
pub fn align(
    computed: &[Vector3<f64>],
    measured: &[Vector3<f64>],
) -> Result<Alignment, MetricsError> {
    let transform = fit_rigid(computed, measured)?;
    let r = transform.rotation_matrix();
    let resid: Vec<Vector3<f64>> = computed
        .iter()
        .zip(measured)
        .map(|(p, m)| m - transform.apply(p))
        .collect();
    let axis = |k: usize, base: bool| {
        rms(resid
            .iter()
            .map(|e| if base { (r.transpose() * e)[k] } else { e[k] }))
    };
    let errors: Vec<f64> = resid.iter().map(|e| e.norm()).collect();
    Ok(Alignment {
        transform,
        axis_rms: [axis(0, false), axis(1, false), axis(2, false)],
        axis_rms_base: [axis(0, true), axis(1, true), axis(2, true)],
        rms: rms(errors.iter().copied()),
        stats: error_stats(&errors).expect("a fit has at least 3 points"),
        errors,
    })
}

/// 3D validation: the nominal and calibrated models side by side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = Validation3dDoc)]
pub struct Validation3d {
    pub points: usize,
    pub nominal: Alignment,
    pub calibrated: Alignment,
    pub improvement: Improvement,
    /// ISO 9283 over rows sharing a `pose` label; `null` when no pose repeats.
    #[serde(default)]
    pub iso9283: Option<IsoComparison>,
    /// Table 4.3: one entry per value of the data's `test` column (`per_test`, which the
    /// caller runs on the errors when the data has that column).
    #[serde(default)]
    pub per_test: Vec<TestStats>,
    /// Where the pose labels came from, as the caller that made them says: `the pose column`
    /// or `repeated joint readings (identical q1..qn)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iso9283_poses_from: Option<String>,
    /// 6D data: the tool frames' orientation error and ISO 9283 orientation accuracy
    /// (`orientation::validate_orientation`, which the caller runs when rows have frames).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation: Option<super::OrientationValidation>,
}

/// Tool points of every configuration; `q` is row-major `points x joints`, radians.
pub fn model_points(geo: &Geometry, q: &[f64]) -> Vec<Vector3<f64>> {
    model_points_on(geo, q, &[])
}

/// Points of every configuration on each row's target (`target[i]`, 0 the tool point; an empty
/// `target` means every row is on the tool point).
pub fn model_points_on(geo: &Geometry, q: &[f64], target: &[usize]) -> Vec<Vector3<f64>> {
    let mut f = Frames::with_joints(geo.joints);
    q.chunks_exact(geo.joints)
        .enumerate()
        .map(|(i, row)| {
            frames_into_target(geo, row, target.get(i).copied().unwrap_or(0), &mut f);
            f.point
        })
        .collect()
}

/// Checks that `q` holds `points` rows of `joints` finite values.
pub(crate) fn check_q(q: &[f64], joints: usize, points: usize) -> Result<(), MetricsError> {
    if q.len() != joints * points {
        return Err(MetricsError::Length {
            what: "the joint values",
            got: q.len(),
            expected: joints * points,
        });
    }
    if !q.iter().all(|v| v.is_finite()) {
        return Err(MetricsError::NonFinite("the joint values"));
    }
    Ok(())
}

/// Validates both models on held-out 3D data: `q` row-major radians, `measured` in mm in the
/// measuring frame, `poses` the optional `pose` column for ISO 9283.
pub fn validate_3d(
    nominal: &Geometry,
    calibrated: &Geometry,
    q: &[f64],
    measured: &[Vector3<f64>],
    target: &[usize],
    poses: Option<&[String]>,
) -> Result<Validation3d, MetricsError> {
    check_q(q, nominal.joints, measured.len())?;
    if let Some(&t) = target
        .iter()
        .find(|&&t| t >= nominal.targets().min(calibrated.targets()))
    {
        return Err(MetricsError::Length {
            what: "the targets of the geometry (a row's target)",
            got: nominal.targets().min(calibrated.targets()),
            expected: t + 1,
        });
    }
    if calibrated.joints != nominal.joints {
        return Err(MetricsError::Length {
            what: "the calibrated geometry's joints",
            got: calibrated.joints,
            expected: nominal.joints,
        });
    }
    let (pn, pc) = (
        model_points_on(nominal, q, target),
        model_points_on(calibrated, q, target),
    );
    let (an, ac) = (align(&pn, measured)?, align(&pc, measured)?);
    let iso9283 = match poses {
        Some(labels) => {
            iso_comparison((&pn, &an.transform), (&pc, &ac.transform), measured, labels)?
        }
        None => None,
    };
    let imp = |b: f64, a: f64| improvement_percent(b, a);
    let improvement = Improvement {
        axis_rms: Some([0, 1, 2].map(|k| imp(an.axis_rms[k], ac.axis_rms[k]))),
        rms: imp(an.rms, ac.rms),
        ..Improvement::of(&an.stats, &ac.stats)
    };
    Ok(Validation3d {
        points: measured.len(),
        nominal: an,
        calibrated: ac,
        improvement,
        iso9283,
        per_test: Vec::new(),
        iso9283_poses_from: None,
        orientation: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::kinematics::{rot_x, rot_y, rot_z};
    use crate::calib::robots::find_preset;

    fn cube() -> Vec<Vector3<f64>> {
        let mut v = Vec::new();
        for &x in &[-100.0, 200.0] {
            for &y in &[-300.0, 300.0] {
                for &z in &[0.0, 350.0] {
                    v.push(Vector3::new(x + 900.0, y, z + 400.0));
                }
            }
        }
        v
    }

    #[test]
    fn a_known_rotation_and_translation_are_recovered_exactly() {
        let r = rot_z(0.7) * rot_y(-0.3) * rot_x(2.1);
        let t = Vector3::new(1500.0, -250.0, 80.0);
        let from = cube();
        let to: Vec<_> = from.iter().map(|p| r * p + t).collect();
        let a = align(&from, &to).unwrap();
        assert!((a.transform.rotation_matrix() - r).abs().max() < 1e-12);
        assert!((a.transform.translation_vector() - t).abs().max() < 1e-9);
        assert!(a.stats.max < 1e-9 && a.rms < 1e-9);
    }

    #[test]
    fn a_mirror_image_is_fitted_by_a_proper_rotation() {
        let from = cube();
        let to: Vec<_> = from.iter().map(|p| Vector3::new(p.x, p.y, -p.z)).collect();
        let t = fit_rigid(&from, &to).unwrap();
        assert!((t.rotation_matrix().determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn misfit_matches_a_hand_computed_four_point_example() {
        // p = (+-10,0,0), (0,+-10,0); errors e = (0,0,3) on the x pair and (0,0,1) on the y pair.
        // sum p e^T = 0, so R = I; t = mean e = (0,0,2); residuals (0,0,+-1): dZ = 1, dX = dY = 0,
        // every |e_i| = 1 (mean 1, std 0). The measuring frame is Rx(90 deg) from the base, so
        // there the residual lies along -y: axis_rms = (0,1,0), axis_rms_base = (0,0,1).
        let p = [(10.0, 0.0), (-10.0, 0.0), (0.0, 10.0), (0.0, -10.0)]
            .map(|(x, y)| Vector3::new(x, y, 0.0));
        let e = [3.0, 3.0, 1.0, 1.0];
        let (q, s) = (
            rot_x(std::f64::consts::FRAC_PI_2),
            Vector3::new(5.0, 6.0, 7.0),
        );
        let m: Vec<_> = (0..4)
            .map(|i| q * (p[i] + Vector3::new(0.0, 0.0, e[i])) + s)
            .collect();
        let a = align(&p, &m).unwrap();
        let close = |x: [f64; 3], y: [f64; 3]| (0..3).all(|k| (x[k] - y[k]).abs() < 1e-12);
        assert!(close(a.axis_rms, [0.0, 1.0, 0.0]), "{:?}", a.axis_rms);
        assert!(
            close(a.axis_rms_base, [0.0, 0.0, 1.0]),
            "{:?}",
            a.axis_rms_base
        );
        let want_t = q * Vector3::new(0.0, 0.0, 2.0) + s;
        assert!((a.transform.translation_vector() - want_t).norm() < 1e-12);
        assert!((a.stats.mean - 1.0).abs() < 1e-12 && a.stats.std_dev < 1e-12);
    }

    #[test]
    fn validate_3d_shows_the_true_model_near_zero_and_the_nominal_far_off() {
        let robot = find_preset("HP20D").unwrap();
        let nominal = robot.geometry();
        let mut truth = nominal.clone();
        truth.values[1] -= 0.099;
        truth.values[4 * 2 + 3] += 1.001f64.to_radians();
        truth.values[24] -= 2.503;
        let q: Vec<f64> = (0..10 * 6)
            .map(|k| ((k * 37 % 17) as f64 / 17.0 - 0.5) * 1.6)
            .collect();
        let r = rot_z(1.2) * rot_x(0.1);
        let measured: Vec<_> = model_points(&truth, &q)
            .iter()
            .map(|p| r * p + Vector3::new(2000.0, 100.0, -300.0))
            .collect();
        let v = validate_3d(&nominal, &truth, &q, &measured, &[], None).unwrap();
        assert!(v.calibrated.stats.max < 1e-9, "{:?}", v.calibrated.stats);
        assert!(v.nominal.stats.mean > 1.0, "{:?}", v.nominal.stats);
        assert!(v.improvement.mean.unwrap() > 99.99);
        assert!(validate_3d(&nominal, &truth, &q[1..], &measured, &[], None).is_err());
    }
}
