//! Orientation validation of 6D data: how far the model's tool frames are from the measured
//! ones on held-out rows.
//!
//! A row's model frame `R_i = R_n Rz(rz) Ry(ry) Rx(rx)` (base frame) is carried into the
//! measuring frame by the rotation `R` of the position alignment (`align`), the commanded frame
//! `C_i = R R_i`; its error is the angle of `C_i^T M_i`, `M_i` the measured frame,
//! `|log(C_i^T M_i)|`, summarised in degrees (RMS, max, `ErrorStats`).
//!
//! ISO 9283 orientation accuracy over rows that repeat a pose: the attained orientations'
//! barycentre relative to the commanded one, `(AP_a, AP_b, AP_c) = mean_j log(C^T M_j)`, the
//! rotations about the commanded frame's x, y and z axes (degrees; the mean of small rotation
//! vectors is the barycentre of the attained angles `a, b, c`).

use super::{ErrorStats, error_stats, group_rows, rms};
use crate::calib::kinematics::{Frames, Geometry, frames_into, tool_rotation};
use crate::calib::objective::rotation_vector;
use crate::calib::rigid::RigidTransform;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The orientation accuracy formula, as named in the output.
pub const AP_ABC_FORMULA: &str = "(AP_a, AP_b, AP_c) = mean_j log(C^T M_j): the barycentre of \
    the attained orientations M_j relative to the commanded one C (the model's tool frame \
    carried into the measuring frame by the rigid alignment fit), about C's x, y, z axes";

/// One model's orientation error on the held-out rows with an orientation (degrees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct OrientationErrors {
    pub rms_deg: f64,
    pub max_deg: f64,
    /// The error angle of each row with an orientation, in input order.
    pub errors_deg: Vec<f64>,
    pub stats: ErrorStats,
}

/// ISO 9283 orientation accuracy of one repeated pose (degrees).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct IsoOrientationPose {
    pub pose: String,
    pub repeats: usize,
    /// `AP_a, AP_b, AP_c`.
    pub ap_abc_deg: [f64; 3],
}

/// ISO 9283 orientation accuracy of one model over every repeated pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct IsoOrientation {
    pub poses: Vec<IsoOrientationPose>,
    /// The largest `|AP_a|, |AP_b|, |AP_c|` over the poses.
    pub ap_abc_max_deg: [f64; 3],
    pub formula: String,
}

/// Orientation validation: the nominal and calibrated models side by side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct OrientationValidation {
    /// Held-out rows with a measured orientation.
    pub rows: usize,
    pub nominal: OrientationErrors,
    pub calibrated: OrientationErrors,
    /// Over rows sharing a pose label; `null` when no pose repeats.
    #[serde(default)]
    pub iso9283_nominal: Option<IsoOrientation>,
    #[serde(default)]
    pub iso9283_calibrated: Option<IsoOrientation>,
}

/// Each row's error rotation vector `log(C_i^T M_i)` (rad), `None` without a measured frame.
fn row_errors(
    geo: &Geometry,
    q: &[f64],
    measured: &[Option<Matrix3<f64>>],
    align: &RigidTransform,
) -> Vec<Option<Vector3<f64>>> {
    let r = align.rotation_matrix();
    let tool = geo.tool();
    let mut f = Frames::with_joints(geo.joints);
    q.chunks_exact(geo.joints)
        .zip(measured)
        .map(|(row, m)| {
            let m = m.as_ref()?;
            frames_into(geo, row, &mut f);
            let c = r * tool_rotation(&f, geo.joints, &tool);
            Some(rotation_vector(&(c.transpose() * m)))
        })
        .collect()
}

fn summary(errors: &[Option<Vector3<f64>>]) -> Option<OrientationErrors> {
    let deg: Vec<f64> = errors
        .iter()
        .flatten()
        .map(|w| w.norm().to_degrees())
        .collect();
    Some(OrientationErrors {
        rms_deg: rms(deg.iter().copied()),
        max_deg: deg.iter().fold(0.0, |m: f64, v| m.max(*v)),
        stats: error_stats(&deg)?,
        errors_deg: deg,
    })
}

fn iso(errors: &[Option<Vector3<f64>>], labels: &[String]) -> Option<IsoOrientation> {
    let poses: Vec<IsoOrientationPose> = group_rows(labels)
        .into_iter()
        .filter_map(|(pose, rows)| {
            let w: Vec<Vector3<f64>> = rows.iter().filter_map(|&i| errors[i]).collect();
            (w.len() >= 2).then(|| {
                let mean = w.iter().sum::<Vector3<f64>>() / w.len() as f64;
                IsoOrientationPose {
                    pose,
                    repeats: w.len(),
                    ap_abc_deg: [mean.x, mean.y, mean.z].map(f64::to_degrees),
                }
            })
        })
        .collect();
    if poses.is_empty() {
        return None;
    }
    let max = |k: usize| {
        poses
            .iter()
            .map(|p| p.ap_abc_deg[k].abs())
            .fold(0.0, f64::max)
    };
    Some(IsoOrientation {
        ap_abc_max_deg: [max(0), max(1), max(2)],
        poses,
        formula: AP_ABC_FORMULA.into(),
    })
}

/// Validates both models' tool frames on held-out rows: `q` row-major radians, `measured` each
/// row's measured frame (measuring frame) or `None`, `aligns` the nominal and calibrated
/// position alignments, `poses` the pose labels for ISO 9283. `None` when no row has a frame
/// or the lengths disagree.
pub fn validate_orientation(
    (nominal, calibrated): (&Geometry, &Geometry),
    q: &[f64],
    measured: &[Option<Matrix3<f64>>],
    (an, ac): (&RigidTransform, &RigidTransform),
    poses: Option<&[String]>,
) -> Option<OrientationValidation> {
    let rows = measured.iter().filter(|m| m.is_some()).count();
    if rows == 0 || q.len() != measured.len() * nominal.joints {
        return None;
    }
    let (en, ec) = (
        row_errors(nominal, q, measured, an),
        row_errors(calibrated, q, measured, ac),
    );
    let iso_of = |e: &[Option<Vector3<f64>>]| {
        poses
            .filter(|p| p.len() == measured.len())
            .and_then(|p| iso(e, p))
    };
    Some(OrientationValidation {
        rows,
        iso9283_nominal: iso_of(&en),
        iso9283_calibrated: iso_of(&ec),
        nominal: summary(&en)?,
        calibrated: summary(&ec)?,
    })
}
