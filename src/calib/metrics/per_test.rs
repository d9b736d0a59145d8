//! Statistics per validation test, in the manner of Table 4.3 ("Step", "Cube", "Roll"): the
//! rows sharing a `test` label, their position errors `|e_i|` after the one alignment fit of
//! the whole held-out set (the "common frame of reference" of §4.2), summarised by
//! `ErrorStats` for the nominal and the calibrated model. For 1D data the errors are the
//! radial residuals `|r_hat_i - r_i|`.

use super::{ErrorStats, Improvement, MetricsError, error_stats, group_rows};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// One test's rows, both models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = TestStatsDoc)]
pub struct TestStats {
    pub test: String,
    pub points: usize,
    pub nominal: ErrorStats,
    pub calibrated: ErrorStats,
    pub improvement: Improvement,
}

/// Statistics of each test (in order of first appearance; blank labels are skipped) from the
/// per-row errors of the two models.
pub fn per_test(
    nominal: &[f64],
    calibrated: &[f64],
    labels: &[String],
) -> Result<Vec<TestStats>, MetricsError> {
    for (what, got) in [
        ("the test labels", labels.len()),
        ("the calibrated errors", calibrated.len()),
    ] {
        if got != nominal.len() {
            return Err(MetricsError::Length {
                what,
                got,
                expected: nominal.len(),
            });
        }
    }
    let mut out = Vec::new();
    for (test, rows) in group_rows(labels) {
        let pick = |e: &[f64]| rows.iter().map(|&i| e[i].abs()).collect::<Vec<f64>>();
        let (Some(n), Some(c)) = (error_stats(&pick(nominal)), error_stats(&pick(calibrated)))
        else {
            continue;
        };
        out.push(TestStats {
            test,
            points: rows.len(),
            improvement: Improvement::of(&n, &c),
            nominal: n,
            calibrated: c,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_test_gets_the_stats_of_its_own_rows() {
        // step rows 0, 2: nominal 1, 3 (mean 2), calibrated 0.5, 0.5 (mean 0.5, 75 % better);
        // cube row 1: nominal 4, calibrated 1 (a single row has std 0).
        let labels = ["step", "cube", "step"].map(String::from);
        let t = per_test(&[1.0, 4.0, -3.0], &[0.5, 1.0, 0.5], &labels).unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!((t[0].test.as_str(), t[0].points), ("step", 2));
        assert_eq!((t[0].nominal.mean, t[0].nominal.max), (2.0, 3.0));
        assert_eq!(t[0].improvement.mean, Some(75.0));
        assert_eq!((t[1].test.as_str(), t[1].calibrated.max), ("cube", 1.0));
        assert_eq!(t[1].nominal.std_dev, 0.0);
        assert!(per_test(&[1.0], &[1.0], &labels).is_err());
    }
}
