//! The outlier screen of a Stage 2 job and its refit without the suspects (`drop_outliers`),
//! rendered into the result document: `outliers`, `dropped_lines`, `outlier_screen`.

use crate::calib::objective::Measurements;
use crate::calib::outliers::{self, K, MAD_TO_SIGMA, MIN_ROWS, MIN_SCALE_MM, Screen};
use crate::calib::stage2::Stage2Result;
use crate::dataset::Dataset;
use serde_json::{Value, json};

/// Screens the rows of a fit; `None` when there are too few rows or no rigid fit.
pub fn screen_fit(meas: &Measurements, res: &Stage2Result) -> Option<Screen> {
    let (basis, r) = outliers::row_residuals(&res.calibrated, meas, &res.point_residuals_after)?;
    outliers::screen(basis, r, &meas.pose, K)
}

/// The file line of data row `i` (the header is line 1).
fn line_of(data: &Dataset, i: usize) -> u64 {
    data.lines.get(i).copied().unwrap_or(i as u64 + 2)
}

/// The suspect rows as `[{line, residual_mm, whole_pose}]`.
pub fn outliers_json(data: &Dataset, s: Option<&Screen>) -> Value {
    let Some(s) = s else { return json!([]) };
    s.suspects
        .iter()
        .zip(&s.whole_pose)
        .map(|(&i, &whole)| {
            let mut v = json!({
                "line": line_of(data, i),
                "row": i,
                "residual_mm": s.residuals[i],
                "whole_pose": whole,
            });
            if let Some(t) = &data.target {
                v["target"] = json!(t[i]);
            }
            v
        })
        .collect()
}

/// The suspects' file lines.
pub fn lines(data: &Dataset, s: &Screen) -> Vec<u64> {
    s.suspects.iter().map(|&i| line_of(data, i)).collect()
}

/// The rule and the screen's numbers (no first fit yet).
pub fn screen_json(s: Option<&Screen>) -> Value {
    let Some(s) = s else {
        return json!({
            "rule": format!("not screened: the screen needs at least {MIN_ROWS} rows"),
        });
    };
    json!({
        "rule": format!(
            "a row is suspect when its residual is more than {K} robust sigmas from the median; robust sigma = {MAD_TO_SIGMA} x the median absolute deviation (at least {MIN_SCALE_MM} mm); residual: {}",
            match s.basis {
                outliers::Basis::Positions => "each measured point's distance from the calibrated model after the rigid fit of the device frame",
                outliers::Basis::Radial => "each row's radial residual",
            }
        ),
        "basis": s.basis.as_str(),
        "k": s.k,
        "median_mm": s.median,
        "scale_mm": s.scale,
        "threshold_mm": s.median + s.threshold(),
        "lower_threshold_mm": s.median - s.threshold(),
        "residuals_mm": s.residuals,
    })
}

/// What the first fit was, and how each estimate moved in the refit (`refit`'s units).
pub fn first_fit_json(first: &Value, refit: &Value) -> Value {
    let empty = vec![];
    let before = first["parameters"].as_array().unwrap_or(&empty);
    let changes: Vec<Value> = refit["parameters"]
        .as_array()
        .unwrap_or(&empty)
        .iter()
        .filter_map(|p| {
            let f = before.iter().find(|b| b["name"] == p["name"])?;
            let (a, b) = (f["estimate"].as_f64()?, p["estimate"].as_f64()?);
            let se = p["std_error"].as_f64();
            Some(json!({
                "name": p["name"],
                "unit": p["unit"],
                "first_fit": a,
                "refit": b,
                "change": b - a,
                "change_in_std_errors": se.filter(|s| *s > 0.0).map(|s| (b - a) / s),
            }))
        })
        .collect();
    let mut out = json!({
        "points": first["points"],
        "rms_before_mm": first["rms_before_mm"],
        "rms_after_mm": first["rms_after_mm"],
        "max_after_mm": first["max_after_mm"],
        "sigma_mm": first["sigma_mm"],
        "parameters": first["parameters"],
        "changes": changes,
    });
    if let Some(v) = first.get("validation") {
        out["validation_rms_mm"] = v["calibrated"]["rms"].clone();
    }
    out
}
