//! ISO 9283 pose accuracy and repeatability over rows that repeat a commanded pose.
//!
//! For a pose visited `n >= 2` times with attained (measured) positions `m_j`:
//! barycentre `m_bar = mean_j m_j`; commanded position `c` = the model's prediction mapped into the
//! measuring frame by the alignment fit, `c = mean_j (R p_j + t)` (the `p_j` agree when the
//! joint readings repeat). Accuracy `AP_p = |m_bar - c|` with components `AP_x, AP_y, AP_z`.
//! Repeatability `RP_l = l_bar + 3 S_l` with `l_j = |m_j - m_bar|` and `S_l` the sample standard
//! deviation of the `l_j`. `RP_l` sees only the measurements, so it is the same for every model.

use super::{IMPROVEMENT_FORMULA, MetricsError, group_rows, improvement_percent};
use crate::calib::rigid::RigidTransform;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The accuracy formula, as named in the output.
pub const AP_FORMULA: &str = "AP_p = sqrt((x_bar - x_c)^2 + (y_bar - y_c)^2 + (z_bar - z_c)^2): \
    distance from the barycentre of the attained positions to the commanded position \
    (the model's prediction mapped into the measuring frame by the rigid alignment fit)";
/// The repeatability formula, as named in the output.
pub const RP_FORMULA: &str = "RP_l = l_bar + 3 S_l, l_j = |attained_j - barycentre|, \
    S_l = sqrt(sum_j (l_j - l_bar)^2 / (n - 1))";

/// ISO 9283 figures of one repeated pose (mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = IsoPoseDoc)]
pub struct IsoPose {
    pub pose: String,
    pub repeats: usize,
    pub ap: f64,
    /// `(x_bar - x_c, y_bar - y_c, z_bar - z_c)`, measuring frame.
    pub ap_xyz: [f64; 3],
    pub rp: f64,
    pub l_mean: f64,
    pub s_l: f64,
}

/// ISO 9283 figures of one model over every repeated pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = IsoReportDoc)]
pub struct IsoReport {
    pub poses: Vec<IsoPose>,
    pub ap_mean: f64,
    pub ap_max: f64,
    pub rp_max: f64,
    pub ap_formula: String,
    pub rp_formula: String,
}

/// ISO 9283 for the nominal and calibrated models side by side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = IsoComparisonDoc)]
pub struct IsoComparison {
    pub nominal: IsoReport,
    pub calibrated: IsoReport,
    pub ap_mean_improvement: Option<f64>,
    pub ap_max_improvement: Option<f64>,
    pub formula: String,
}

/// ISO 9283 over rows sharing a `pose` label (blank labels and single rows are skipped);
/// `None` when no pose repeats. `computed` are model points in the robot base frame.
pub fn iso9283(
    computed: &[Vector3<f64>],
    measured: &[Vector3<f64>],
    transform: &RigidTransform,
    labels: &[String],
) -> Result<Option<IsoReport>, MetricsError> {
    for (what, got) in [
        ("the pose labels", labels.len()),
        ("the computed points", computed.len()),
    ] {
        if got != measured.len() {
            return Err(MetricsError::Length {
                what,
                got,
                expected: measured.len(),
            });
        }
    }
    let poses: Vec<IsoPose> = group_rows(labels)
        .into_iter()
        .filter(|(_, rows)| rows.len() >= 2)
        .map(|(pose, rows)| iso_pose(pose, &rows, computed, measured, transform))
        .collect();
    if poses.is_empty() {
        return Ok(None);
    }
    let ap_mean = poses.iter().map(|p| p.ap).sum::<f64>() / poses.len() as f64;
    let max = |f: fn(&IsoPose) -> f64| poses.iter().map(f).fold(0.0, f64::max);
    Ok(Some(IsoReport {
        ap_mean,
        ap_max: max(|p| p.ap),
        rp_max: max(|p| p.rp),
        poses,
        ap_formula: AP_FORMULA.into(),
        rp_formula: RP_FORMULA.into(),
    }))
}

fn iso_pose(
    pose: String,
    rows: &[usize],
    computed: &[Vector3<f64>],
    measured: &[Vector3<f64>],
    transform: &RigidTransform,
) -> IsoPose {
    let n = rows.len() as f64;
    let bary = rows.iter().map(|&i| measured[i]).sum::<Vector3<f64>>() / n;
    let commanded = rows
        .iter()
        .map(|&i| transform.apply(&computed[i]))
        .sum::<Vector3<f64>>()
        / n;
    let l: Vec<f64> = rows.iter().map(|&i| (measured[i] - bary).norm()).collect();
    let l_mean = l.iter().sum::<f64>() / n;
    let s_l = (l.iter().map(|v| (v - l_mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let d = bary - commanded;
    IsoPose {
        pose,
        repeats: rows.len(),
        ap: d.norm(),
        ap_xyz: [d.x, d.y, d.z],
        rp: l_mean + 3.0 * s_l,
        l_mean,
        s_l,
    }
}

/// ISO 9283 of both models, each with its own alignment transform.
pub(crate) fn iso_comparison(
    nominal: (&[Vector3<f64>], &RigidTransform),
    calibrated: (&[Vector3<f64>], &RigidTransform),
    measured: &[Vector3<f64>],
    labels: &[String],
) -> Result<Option<IsoComparison>, MetricsError> {
    let n = iso9283(nominal.0, measured, nominal.1, labels)?;
    let c = iso9283(calibrated.0, measured, calibrated.1, labels)?;
    Ok(n.zip(c).map(|(nominal, calibrated)| IsoComparison {
        ap_mean_improvement: improvement_percent(nominal.ap_mean, calibrated.ap_mean),
        ap_max_improvement: improvement_percent(nominal.ap_max, calibrated.ap_max),
        nominal,
        calibrated,
        formula: IMPROVEMENT_FORMULA.into(),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix3;

    #[test]
    fn iso_figures_match_a_hand_computed_three_repeat_example() {
        // Pose P1 attained at (1,0,0), (-1,0,0), (0,0,0): barycentre (0,0,0), l = 1, 1, 0,
        // l_bar = 2/3, S_l = sqrt(((1/3)^2 + (1/3)^2 + (2/3)^2) / 2) = sqrt(1/3),
        // RP = 2/3 + 3 sqrt(1/3) = 2.3987. The model says (2,3,0); the fit adds (1,1,0), so the
        // commanded position is (3,4,0) and AP = |(0,0,0) - (3,4,0)| = 5. P2 has one row: skipped.
        let v = |x: f64, y: f64, z: f64| Vector3::new(x, y, z);
        let measured = [v(1., 0., 0.), v(-1., 0., 0.), v(9., 9., 9.), v(0., 0., 0.)];
        let computed = [v(2., 3., 0.), v(2., 3., 0.), v(7., 7., 7.), v(2., 3., 0.)];
        let labels = ["P1", "P1", "P2", "P1"].map(String::from);
        let t = RigidTransform::new(&Matrix3::identity(), &v(1., 1., 0.));
        let r = iso9283(&computed, &measured, &t, &labels).unwrap().unwrap();
        assert_eq!(r.poses.len(), 1);
        let p = &r.poses[0];
        assert_eq!((p.pose.as_str(), p.repeats), ("P1", 3));
        assert!((p.ap - 5.0).abs() < 1e-12 && (p.ap_xyz[0] + 3.0).abs() < 1e-12);
        assert!((p.l_mean - 2.0 / 3.0).abs() < 1e-12);
        assert!((p.s_l - (1.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((p.rp - (2.0 / 3.0 + 3.0 * (1.0f64 / 3.0).sqrt())).abs() < 1e-12);
        assert!((r.ap_max - 5.0).abs() < 1e-12 && r.ap_formula.starts_with("AP_p"));
    }

    #[test]
    fn no_repeated_pose_gives_none_and_a_short_label_column_is_refused() {
        let p = vec![Vector3::zeros(); 2];
        let t = RigidTransform::new(&Matrix3::identity(), &Vector3::zeros());
        let labels = ["a", "b"].map(String::from);
        assert_eq!(iso9283(&p, &p, &t, &labels).unwrap(), None);
        assert!(iso9283(&p, &p, &t, &labels[..1]).is_err());
    }
}
