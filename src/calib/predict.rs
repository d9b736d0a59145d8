//! Prediction: where the whole model puts the tool for given joint readings.
//!
//! For readings `q` (the controller's, without DH offsets) the tool frame is
//! `T(q) = A_1(theta_1) ... A_n(theta_n) A_tool` with
//! `theta_i = q_i + offset_i + c_i tau_i(q) + sum_k s_ik sin(k q_i) + c_ik cos(k q_i)`:
//! the geometry and the pose-dependent joint errors (compliance under gravity, transmission
//! harmonics) of `kinematics::frames_into`. The point is the tool frame's origin in the base
//! frame (mm); its orientation is `rx, ry, rz` in degrees with `R = Rz(rz) Ry(ry) Rx(rx)`, the
//! convention of the tool of eq. (3.3). Readings are degrees at this interface.

use super::correct::ik::matrix_rpy;
use super::kinematics::{Geometry, tool_pose};
use super::robots::{MAX_ANGLE_DEG, MagnitudeError, check_magnitude};
use serde::{Deserialize, Serialize};

/// One predicted tool pose: the point in mm, and the orientation in degrees when asked for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[schema(as = PredictionPoint)]
pub struct PredictedPoint {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    /// `R = Rz(rz) Ry(ry) Rx(rx)` of the tool frame, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rx: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ry: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rz: Option<f64>,
}

/// A refusal of prediction input; `row` counts from 1.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictError {
    #[error("row {row} has {got} joint values but the robot has {expected} joints")]
    Joints {
        row: usize,
        got: usize,
        expected: usize,
    },
    #[error("row {row}: {source}")]
    Magnitude {
        row: usize,
        #[source]
        source: MagnitudeError,
    },
}

/// Checks one row of readings (degrees): one value per joint, finite, within `MAX_ANGLE_DEG`.
pub fn check_row(row: usize, q_deg: &[f64], joints: usize) -> Result<(), PredictError> {
    if q_deg.len() != joints {
        return Err(PredictError::Joints {
            row,
            got: q_deg.len(),
            expected: joints,
        });
    }
    for (k, v) in q_deg.iter().enumerate() {
        check_magnitude(&format!("q{}", k + 1), *v, MAX_ANGLE_DEG, "degrees")
            .map_err(|source| PredictError::Magnitude { row, source })?;
    }
    Ok(())
}

/// The tool pose of `geo` at readings `q_deg` (degrees), with the orientation if `orientation`.
pub fn predict_one(geo: &Geometry, q_deg: &[f64], orientation: bool) -> PredictedPoint {
    let q: Vec<f64> = q_deg.iter().map(|v| v.to_radians()).collect();
    let (r, p) = tool_pose(geo, &q);
    let rpy = orientation.then(|| matrix_rpy(&r).map(f64::to_degrees));
    PredictedPoint {
        x: p.x,
        y: p.y,
        z: p.z,
        rx: rpy.map(|a| a[0]),
        ry: rpy.map(|a| a[1]),
        rz: rpy.map(|a| a[2]),
    }
}

/// The tool poses of `geo` at each row of readings (degrees), every row checked first.
pub fn predict(
    geo: &Geometry,
    rows: &[Vec<f64>],
    orientation: bool,
) -> Result<Vec<PredictedPoint>, PredictError> {
    for (i, q) in rows.iter().enumerate() {
        check_row(i + 1, q, geo.joints)?;
    }
    Ok(rows
        .iter()
        .map(|q| predict_one(geo, q, orientation))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::correct::ik::rpy_matrix;
    use crate::calib::kinematics::{Frames, frames_into};
    use crate::calib::robots::{MassSpec, RobotSpec, find_preset};

    /// A calibrated robot file as a result carries it: HP20D with compliance, harmonics and a
    /// payload, read back through the robot file's own parser.
    fn calibrated_file() -> RobotSpec {
        let mut spec = find_preset("HP20D").unwrap().to_spec();
        spec.joints[1].a += 0.4;
        spec.nongeometric = [("c2", 2.5), ("c3", -1.5), ("h1_s1", 0.01), ("h2_c2", -0.02)]
            .into_iter()
            .map(|(k, v)| (k.to_string(), v))
            .collect();
        spec.payload = Some(MassSpec {
            mass_kg: 8.0,
            x: 0.0,
            y: 0.0,
            z: 120.0,
        });
        let text = serde_json::to_string(&spec).unwrap();
        serde_json::from_str(&text).unwrap()
    }

    fn poses() -> Vec<Vec<f64>> {
        vec![
            vec![10.0, 20.0, -10.0, 5.0, 30.0, 0.0],
            vec![-35.0, 45.0, 20.0, -60.0, -40.0, 90.0],
            vec![80.0, -10.0, 30.0, 120.0, 60.0, -150.0],
        ]
    }

    #[test]
    fn predict_is_the_whole_models_forward_kinematics() {
        let robot = calibrated_file().to_robot().unwrap();
        let whole = robot.geometry();
        assert!(whole.has_joint_errors());
        let mut geometric_only = robot.clone();
        geometric_only.joint_errors.clear();
        let rigid = geometric_only.geometry();
        assert!(!rigid.has_joint_errors());
        let out = predict(&whole, &poses(), true).unwrap();
        let mut f = Frames::with_joints(6);
        for (q_deg, p) in poses().iter().zip(&out) {
            let q: Vec<f64> = q_deg.iter().map(|v| v.to_radians()).collect();
            frames_into(&whole, &q, &mut f);
            let got = nalgebra::Vector3::new(p.x, p.y, p.z);
            assert!((got - f.point).norm() < 1e-9, "{got} vs {}", f.point);
            let t = whole.tool();
            let r_want = f.rots[6] * rpy_matrix([t.rx, t.ry, t.rz]);
            let r_got =
                rpy_matrix([p.rx.unwrap(), p.ry.unwrap(), p.rz.unwrap()].map(f64::to_radians));
            assert!((r_got - r_want).abs().max() < 1e-9);
            let (_, geometric) = tool_pose(&rigid, &q);
            let apart = (got - geometric).norm();
            assert!(
                apart > 0.05,
                "the joint errors move the point by {apart} mm"
            );
        }
        let plain = predict(&whole, &poses(), false).unwrap();
        assert!(plain.iter().all(|p| p.rx.is_none() && p.rz.is_none()));
        assert_eq!(
            (plain[1].x, plain[1].y, plain[1].z),
            (out[1].x, out[1].y, out[1].z)
        );
    }

    #[test]
    fn bad_rows_are_refused_by_row_and_joint() {
        let geo = find_preset("HP20D").unwrap().geometry();
        let mut rows = poses();
        rows[1].pop();
        let e = predict(&geo, &rows, false).unwrap_err().to_string();
        assert!(e.contains("row 2 has 5 joint values"), "{e}");
        let mut rows = poses();
        rows[2][3] = f64::NAN;
        let e = predict(&geo, &rows, false).unwrap_err().to_string();
        assert!(e.contains("row 3: q4 is not a finite number"), "{e}");
        rows[2][3] = 1e5;
        let e = predict(&geo, &rows, false).unwrap_err().to_string();
        assert!(e.contains("row 3: q4") && e.contains("3600"), "{e}");
    }
}
