//! The outlier screen of a Stage 2 job and its refit without the suspects (`drop_outliers`),
//! rendered into the result document: `outliers`, `dropped_lines`, `outlier_screen`.

use crate::calib::objective::Measurements;
use crate::calib::outliers::{self, K, MAD_TO_SIGMA, MIN_ROWS, MIN_SCALE_MM, Screen};
use crate::calib::stage2::Stage2Result;
use crate::dataset::Dataset;
use crate::docs::{EstimateChange, FirstFit, OutlierRow, OutlierScreen, Stage2Doc};

/// Screens the rows of a fit; `None` when there are too few rows or no rigid fit.
pub fn screen_fit(meas: &Measurements, res: &Stage2Result) -> Option<Screen> {
    let (basis, r) = outliers::row_residuals(&res.calibrated, meas, &res.point_residuals_after)?;
    outliers::screen(basis, r, &meas.pose, K)
}

/// The file line of data row `i` (the header is line 1).
fn line_of(data: &Dataset, i: usize) -> u64 {
    data.lines.get(i).copied().unwrap_or(i as u64 + 2)
}

/// The suspect rows: line, row, residual, whether the whole pose is suspect, target.
pub fn outlier_rows(data: &Dataset, s: Option<&Screen>) -> Vec<OutlierRow> {
    let Some(s) = s else { return Vec::new() };
    s.suspects
        .iter()
        .zip(&s.whole_pose)
        .map(|(&i, &whole)| OutlierRow {
            line: line_of(data, i),
            row: i,
            residual_mm: s.residuals[i],
            whole_pose: whole,
            target: data.target.as_ref().map(|t| t[i].clone()),
        })
        .collect()
}

/// The suspects' file lines.
pub fn lines(data: &Dataset, s: &Screen) -> Vec<u64> {
    s.suspects.iter().map(|&i| line_of(data, i)).collect()
}

/// The rule and the screen's numbers (no first fit yet).
pub fn screen_doc(s: Option<&Screen>) -> OutlierScreen {
    let Some(s) = s else {
        return OutlierScreen {
            rule: format!("not screened: the screen needs at least {MIN_ROWS} rows"),
            basis: None,
            k: None,
            median_mm: None,
            scale_mm: None,
            threshold_mm: None,
            lower_threshold_mm: None,
            residuals_mm: None,
            first_fit: None,
        };
    };
    OutlierScreen {
        rule: format!(
            "a row is suspect when its residual is more than {K} robust sigmas from the median; robust sigma = {MAD_TO_SIGMA} x the median absolute deviation (at least {MIN_SCALE_MM} mm); residual: {}",
            match s.basis {
                outliers::Basis::Positions =>
                    "each measured point's distance from the calibrated model after the rigid fit of the device frame",
                outliers::Basis::Radial => "each row's radial residual",
            }
        ),
        basis: Some(s.basis.as_str().into()),
        k: Some(s.k),
        median_mm: Some(s.median),
        scale_mm: Some(s.scale),
        threshold_mm: Some(s.median + s.threshold()),
        lower_threshold_mm: Some(s.median - s.threshold()),
        residuals_mm: Some(s.residuals.clone()),
        first_fit: None,
    }
}

/// What the first fit was, and how each estimate moved in the refit (`refit`'s units).
pub fn first_fit(first: &Stage2Doc, refit: &Stage2Doc) -> FirstFit {
    let changes = refit
        .parameters
        .iter()
        .filter_map(|p| {
            let f = first.parameters.iter().find(|b| b.name == p.name)?;
            let (a, b) = (f.estimate, p.estimate);
            Some(EstimateChange {
                name: p.name.clone(),
                unit: p.unit.clone(),
                first_fit: a,
                refit: b,
                change: b - a,
                change_in_std_errors: Some(p.std_error)
                    .filter(|s| s.is_finite() && *s > 0.0)
                    .map(|s| (b - a) / s),
            })
        })
        .collect();
    FirstFit {
        points: first.points,
        rms_before_mm: first.rms_before_mm,
        rms_after_mm: first.rms_after_mm,
        max_after_mm: first.max_after_mm,
        sigma_mm: first.sigma_mm,
        parameters: first.parameters.clone(),
        changes,
        validation_rms_mm: first.validation.as_ref().map(|v| v.calibrated_rms()),
    }
}
