//! The rigid fit (Kabsch/Horn) of one point set onto another: the one copy, used by the
//! validation's alignment (`metrics::align`), the positions objective's device frame
//! (`objective::positions`), target location and model auto.
//!
//! The rigid transform `(R, t)` (no scale) minimising `sum |q_i - (R p_i + t)|^2`: with the
//! centroids `p_bar`, `q_bar` and `H = sum (p_i - p_bar)(q_i - q_bar)^T = U S V^T`,
//! `R = V diag(1, 1, det(V U^T)) U^T` (the last sign rules out a reflection), `t = q_bar - R p_bar`.
//!
//! A leaf: it uses nalgebra and nothing else of the core.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A rigid transform `x -> R x + t` (mm); `rotation` is row-major.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = RigidTransformDoc)]
pub struct RigidTransform {
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
}

impl RigidTransform {
    pub fn new(r: &Matrix3<f64>, t: &Vector3<f64>) -> Self {
        let row = |i: usize| [r[(i, 0)], r[(i, 1)], r[(i, 2)]];
        RigidTransform {
            rotation: [row(0), row(1), row(2)],
            translation: [t.x, t.y, t.z],
        }
    }

    pub fn rotation_matrix(&self) -> Matrix3<f64> {
        let r = &self.rotation;
        Matrix3::new(
            r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
        )
    }

    pub fn translation_vector(&self) -> Vector3<f64> {
        Vector3::from(self.translation)
    }

    /// `R p + t`.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation_matrix() * p + self.translation_vector()
    }
}

/// Why two point sets have no rigid fit (the messages read as `metrics::MetricsError`'s).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RigidError {
    #[error("the measured points has {got} entries but {expected} were expected")]
    Length { got: usize, expected: usize },
    #[error("need at least 3 points for a rigid fit, got {got}")]
    TooFew { got: usize },
    #[error("{0} contains a value that is not a finite number")]
    NonFinite(&'static str),
}

/// The rigid transform (no scale) that best maps `from` onto `to` in least squares.
pub fn fit_rigid(from: &[Vector3<f64>], to: &[Vector3<f64>]) -> Result<RigidTransform, RigidError> {
    check_points(from, to)?;
    let n = from.len() as f64;
    let cf = from.iter().sum::<Vector3<f64>>() / n;
    let ct = to.iter().sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (f, t) in from.iter().zip(to) {
        h += (f - cf) * (t - ct).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = match (svd.u, svd.v_t) {
        (Some(u), Some(v_t)) => (u, v_t),
        _ => return Err(RigidError::NonFinite("the points")),
    };
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    Ok(RigidTransform::new(&r, &(ct - r * cf)))
}

fn check_points(from: &[Vector3<f64>], to: &[Vector3<f64>]) -> Result<(), RigidError> {
    if from.len() != to.len() {
        return Err(RigidError::Length {
            got: to.len(),
            expected: from.len(),
        });
    }
    if from.len() < 3 {
        return Err(RigidError::TooFew { got: from.len() });
    }
    let finite = |p: &Vector3<f64>| p.iter().all(|v| v.is_finite());
    if !from.iter().all(finite) {
        return Err(RigidError::NonFinite("the computed points"));
    }
    if !to.iter().all(finite) {
        return Err(RigidError::NonFinite("the measured points"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rigid_fit_needs_three_finite_points_of_each_set() {
        let p = vec![Vector3::new(1.0, 2.0, 3.0); 3];
        assert_eq!(
            fit_rigid(&p, &p[..2]),
            Err(RigidError::Length {
                got: 2,
                expected: 3
            })
        );
        assert_eq!(
            fit_rigid(&p[..2], &p[..2]).unwrap_err().to_string(),
            "need at least 3 points for a rigid fit, got 2"
        );
        let mut q = p.clone();
        q[1].y = f64::NAN;
        assert_eq!(
            fit_rigid(&p, &q),
            Err(RigidError::NonFinite("the measured points"))
        );
    }
}
