//! What a calibration leaves, against each joint. A kinematic (DH) model explains errors that
//! are fixed in each link's frame; what it leaves and that still follows a joint angle is not
//! geometric: gravity bends the arm with a torque that goes with the cosine of the shoulder
//! and elbow angles, and a gear's once-per-turn error with the sine and cosine of its angle.
//! Both show as a first harmonic of the angle, so for each joint `i` the residual `r` is fitted
//! by least squares as `r ≈ a + b sin q_i + c cos q_i` and the share of its variance that the
//! fit explains is reported, adjusted for the three unknowns:
//! `R²_adj = 1 - (1 - R²)(n - 1)/(n - 3)`, clamped to `[0, 1]`. On a small range of `q_i` the
//! harmonic is close to a parabola, so a slow drift with the angle shows too.

/// The share of the residual's variance a first harmonic of one joint's angle explains.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointTrend {
    /// 1-based joint number.
    pub joint: usize,
    /// Adjusted R², 0 (no relation) to 1 (the residual is a harmonic of this angle).
    pub r2: f64,
}

/// Below this adjusted R² a joint is said not to explain the residual.
pub const NOTABLE_R2: f64 = 0.1;

/// One trend per joint, in joint order. `q_deg` is row-major `points x joints`, `residual`
/// one value per point. Fewer than 6 points, or a residual without variance, gives R² 0.
pub fn joint_trends(q_deg: &[f64], joints: usize, residual: &[f64]) -> Vec<JointTrend> {
    let n = residual.len();
    (0..joints)
        .map(|j| {
            let r2 = if n < 6 || q_deg.len() != n * joints {
                0.0
            } else {
                harmonic_r2((0..n).map(|i| q_deg[i * joints + j].to_radians()), residual)
            };
            JointTrend { joint: j + 1, r2 }
        })
        .collect()
}

/// The joints in order of how much of the residual they explain, strongest first.
pub fn ranked(mut trends: Vec<JointTrend>) -> Vec<JointTrend> {
    trends.sort_by(|a, b| b.r2.total_cmp(&a.r2));
    trends
}

/// Adjusted R² of `r ≈ a + b sin q + c cos q`, from the 3 x 3 normal equations.
fn harmonic_r2(q: impl Iterator<Item = f64>, r: &[f64]) -> f64 {
    let n = r.len() as f64;
    let mean = r.iter().sum::<f64>() / n;
    let total: f64 = r.iter().map(|v| (v - mean).powi(2)).sum();
    if total <= f64::EPSILON * n * mean.abs().max(1.0) {
        return 0.0;
    }
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    let rows: Vec<nalgebra::Vector3<f64>> = q
        .map(|a| nalgebra::Vector3::new(1.0, a.sin(), a.cos()))
        .collect();
    for (row, &v) in rows.iter().zip(r) {
        ata += row * row.transpose();
        atb += row * v;
    }
    // A joint that never moved (or moved by a full turn only) leaves the system singular:
    // its angle explains nothing.
    let Some(coef) = ata.lu().solve(&atb) else {
        return 0.0;
    };
    let left: f64 = rows
        .iter()
        .zip(r)
        .map(|(row, &v)| (v - coef.dot(row)).powi(2))
        .sum();
    let r2 = 1.0 - left / total;
    (1.0 - (1.0 - r2) * (n - 1.0) / (n - 3.0)).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(n: usize) -> Vec<f64> {
        // Two joints over different ranges, not related to each other.
        (0..n)
            .flat_map(|i| {
                let a = -120.0 + 240.0 * (i as f64 * 0.618).fract();
                let b = -60.0 + 120.0 * (i as f64 * 0.414).fract();
                [a, b]
            })
            .collect()
    }

    #[test]
    fn a_residual_that_follows_one_joint_is_put_on_that_joint() {
        let q = rows(200);
        // Gravity-like: 0.3 mm times the cosine of joint 2, plus noise-like scatter.
        let r: Vec<f64> = (0..200)
            .map(|i| {
                0.3 * q[i * 2 + 1].to_radians().cos() + 0.02 * ((i * 37 % 11) as f64 - 5.0) / 5.0
            })
            .collect();
        let t = ranked(joint_trends(&q, 2, &r));
        assert_eq!(t[0].joint, 2, "{t:?}");
        assert!(t[0].r2 > 0.8 && t[1].r2 < NOTABLE_R2, "{t:?}");
    }

    #[test]
    fn scatter_alone_is_put_on_no_joint() {
        let q = rows(300);
        let r: Vec<f64> = (0..300)
            .map(|i| ((i * 7919 % 101) as f64) / 101.0)
            .collect();
        for t in joint_trends(&q, 2, &r) {
            assert!(t.r2 < NOTABLE_R2, "{t:?}");
        }
        // Too few points, or a constant residual: nothing to say.
        assert!(
            joint_trends(&q[..8], 2, &r[..4])
                .iter()
                .all(|t| t.r2 == 0.0)
        );
        assert!(
            joint_trends(&q, 2, &vec![0.5; 300])
                .iter()
                .all(|t| t.r2 == 0.0)
        );
    }
}
