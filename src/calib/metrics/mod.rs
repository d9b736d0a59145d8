//! Validation statistics of chapter 4: how far a model's predictions are from held-out measurements.
//!
//! - `align`: the alignment test of §4.1 (Table 4.1): best rigid fit, no scale, of the computed
//!   points onto the measured ones, the misfit RMS per axis `dX, dY, dZ`, and the position-error
//!   statistics of Table 4.3 (mean, min, max, spread, standard deviation).
//! - `radial`: the 1D "deviation" metric of §4.2 (Table 4.6) and radial residual statistics.
//! - `iso`: ISO 9283 position accuracy `AP_p` and repeatability `RP_l` over repeated poses.
//! - `orientation`: 6D data, the tool frames' error angle and ISO 9283's `AP_a, AP_b, AP_c`.
//! - `per_test`: the statistics of each validation test (step, cube, roll of Table 4.3).
//!
//! Every comparison gives the improvement percent `(before - after) / before * 100` as Table 4.5
//! computes it (the formula printed in §4.1 divides by "after", a typo the table values refute).

pub mod align;
pub mod iso;
pub mod orientation;
pub mod per_test;
pub mod radial;
pub mod trend;

pub use crate::calib::rigid::RigidTransform;
pub use align::{Alignment, Validation3d, align, model_points, validate_3d};
pub use iso::{IsoComparison, IsoPose, IsoReport, iso9283};
pub use orientation::{
    IsoOrientation, IsoOrientationPose, OrientationErrors, OrientationValidation,
    validate_orientation,
};
pub use per_test::{TestStats, per_test};
pub use radial::{
    GroupDeviation, Improvement1d, Radial1d, Validation1d, fit_encoder, radial_metrics, validate_1d,
};

use crate::calib::rigid::RigidError;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A refusal of validation input; the message says what to change.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    #[error("{what} has {got} entries but {expected} were expected")]
    Length {
        what: &'static str,
        got: usize,
        expected: usize,
    },
    #[error("need at least {need} points for {what}, got {got}")]
    TooFew {
        what: &'static str,
        need: usize,
        got: usize,
    },
    #[error("{0} contains a value that is not a finite number")]
    NonFinite(&'static str),
}

impl From<RigidError> for MetricsError {
    fn from(e: RigidError) -> Self {
        match e {
            RigidError::Length { got, expected } => MetricsError::Length {
                what: "the measured points",
                got,
                expected,
            },
            RigidError::TooFew { got } => MetricsError::TooFew {
                what: "a rigid fit",
                need: 3,
                got,
            },
            RigidError::NonFinite(what) => MetricsError::NonFinite(what),
        }
    }
}

/// Statistics of a set of errors (Table 4.3), mm; `std_dev` is the sample standard deviation
/// (n - 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = ErrorStatsDoc)]
pub struct ErrorStats {
    pub count: usize,
    pub mean: f64,
    pub min: f64,
    pub max: f64,
    /// `max - min`.
    pub spread: f64,
    /// `sqrt(sum (e - mean)^2 / (n - 1))`, 0 for a single value.
    pub std_dev: f64,
    /// `sqrt(sum e^2 / n)`.
    pub rms: f64,
}

/// Statistics of `values`, or `None` when there are none.
pub fn error_stats(values: &[f64]) -> Option<ErrorStats> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let nf = n as f64;
    let mean = values.iter().sum::<f64>() / nf;
    let (min, max) = values
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
    let std_dev = if n > 1 { (ss / (nf - 1.0)).sqrt() } else { 0.0 };
    let rms = (values.iter().map(|v| v * v).sum::<f64>() / nf).sqrt();
    Some(ErrorStats {
        count: n,
        mean,
        min,
        max,
        spread: max - min,
        std_dev,
        rms,
    })
}

/// The improvement `(before - after) / before * 100` of Table 4.5, `None` when `before` is 0.
pub fn improvement_percent(before: f64, after: f64) -> Option<f64> {
    let p = (before - after) / before * 100.0;
    (before != 0.0 && p.is_finite()).then_some(p)
}

/// The formula `improvement_percent` applies, for outputs that name it.
pub const IMPROVEMENT_FORMULA: &str = "improvement % = (before - after) / before * 100";

/// Improvement percents of the calibrated model over the nominal one (`improvement_percent`;
/// `null` where the nominal figure is 0): of the error statistics and, in a 3D validation, of
/// the alignment's `dX, dY, dZ`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = ImprovementDoc)]
pub struct Improvement {
    /// 3D validation only: `dX, dY, dZ` (Table 4.1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis_rms: Option<[Option<f64>; 3]>,
    pub rms: Option<f64>,
    pub mean: Option<f64>,
    pub max: Option<f64>,
    pub std_dev: Option<f64>,
    pub formula: String,
}

impl Improvement {
    /// The improvement of the statistics `calibrated` over `nominal` (no `axis_rms`).
    pub fn of(nominal: &ErrorStats, calibrated: &ErrorStats) -> Self {
        Improvement {
            axis_rms: None,
            rms: improvement_percent(nominal.rms, calibrated.rms),
            mean: improvement_percent(nominal.mean, calibrated.mean),
            max: improvement_percent(nominal.max, calibrated.max),
            std_dev: improvement_percent(nominal.std_dev, calibrated.std_dev),
            formula: IMPROVEMENT_FORMULA.into(),
        }
    }
}

/// Root mean square of `values` (0 for none).
pub(crate) fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for v in values {
        s += v * v;
        n += 1;
    }
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}

/// Indices of rows grouped by label, in order of first appearance.
pub(crate) fn group_rows(labels: &[String]) -> Vec<(String, Vec<usize>)> {
    let mut out: Vec<(String, Vec<usize>)> = Vec::new();
    let mut index = std::collections::HashMap::new();
    for (i, l) in labels.iter().enumerate() {
        let l = l.trim();
        if l.is_empty() {
            continue;
        }
        let k = *index.entry(l.to_string()).or_insert_with(|| {
            out.push((l.to_string(), Vec::new()));
            out.len() - 1
        });
        out[k].1.push(i);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_stats_match_a_hand_computed_four_point_example() {
        // errors 1, 2, 3, 6: mean 3, min 1, max 6, spread 5,
        // squared deviations 4 + 1 + 0 + 9 = 14, sample variance 14/3, std sqrt(14/3) = 2.1602;
        // sum of squares 1 + 4 + 9 + 36 = 50, rms sqrt(50/4) = 3.5355.
        let s = error_stats(&[1.0, 2.0, 3.0, 6.0]).unwrap();
        assert_eq!(s.count, 4);
        assert_eq!((s.mean, s.min, s.max, s.spread), (3.0, 1.0, 6.0, 5.0));
        assert!((s.std_dev - (14.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert!((s.rms - 12.5f64.sqrt()).abs() < 1e-15);
        assert_eq!(error_stats(&[2.5]).unwrap().std_dev, 0.0);
        assert!(error_stats(&[]).is_none());
    }

    #[test]
    fn improvement_divides_by_before_as_table_4_5_does() {
        // Table 4.1 dX 7.4553 -> 0.2798 gives Table 4.5's 96.24 %.
        let p = improvement_percent(7.4553, 0.2798).unwrap();
        assert!((p - 96.24).abs() < 0.01, "{p}");
        // Table 4.3 step mean 0.237 -> 0.043 gives 81.86 %.
        let p = improvement_percent(0.237, 0.043).unwrap();
        assert!((p - 81.86).abs() < 0.005, "{p}");
        assert!(improvement_percent(0.0, 0.1).is_none());
        assert_eq!(improvement_percent(2.0, 3.0), Some(-50.0));
    }

    #[test]
    fn rows_group_by_label_in_order_and_blank_labels_are_skipped() {
        let labels: Vec<String> = ["b", "a", "b", "", " a "].map(String::from).to_vec();
        let g = group_rows(&labels);
        assert_eq!(g, vec![("b".into(), vec![0, 2]), ("a".into(), vec![1, 4])]);
    }
}
