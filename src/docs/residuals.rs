//! The remaining error of each point with its joint readings: what the report's per-joint plots
//! show (`render::verdict`), as a document the GUI draws the same plots from. The points are
//! the held-out data's when the job was validated (the position error after the alignment fit
//! for 3D, the radial residual for 1D), else the calibration data's (the fit's residuals).

use super::Stage2Doc;
use crate::calib::metrics::trend::joint_trends;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// Which points the residuals are of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ResidualPoints {
    /// The held-out (validation) data's points.
    HeldOut,
    /// The calibration data's points (no held-out data was given).
    Calibration,
}

/// One job's remaining error per point against its joint readings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct JointResidualsDoc {
    pub points_from: ResidualPoints,
    /// Joints per reading.
    #[schema(minimum = 1)]
    pub joints: usize,
    /// The calibrated model's remaining error at each point, mm.
    pub residuals_mm: Vec<f64>,
    /// The joint readings of each point (one array of `joints` values per point), degrees.
    pub q_deg: Vec<Vec<f64>>,
    /// Per joint, in joint order: the adjusted R² (0 to 1) of a first harmonic of its angle
    /// fitted to the residuals (`calib::metrics::trend`).
    pub r2: Vec<f64>,
}

/// The residuals the report plots paired with `q_deg` (row-major `points x joints`, degrees,
/// the readings of the held-out data when `d` was validated, else of the calibration data);
/// `None` when the readings do not match the points one to one.
pub fn joint_residuals(d: &Stage2Doc, joints: usize, q_deg: &[f64]) -> Option<JointResidualsDoc> {
    let (points_from, errors) = match &d.validation {
        Some(v) => (ResidualPoints::HeldOut, v.calibrated_errors()),
        None => (ResidualPoints::Calibration, &d.point_residuals_after_mm[..]),
    };
    if joints == 0 || q_deg.len() != joints * errors.len() {
        return None;
    }
    Some(JointResidualsDoc {
        points_from,
        joints,
        residuals_mm: errors.to_vec(),
        q_deg: q_deg.chunks(joints).map(<[f64]>::to_vec).collect(),
        r2: joint_trends(q_deg, joints, errors)
            .iter()
            .map(|t| t.r2)
            .collect(),
    })
}
