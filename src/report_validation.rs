//! The validation summary of `kincal calibrate --validate` as text: nominal against calibrated
//! on the held-out set, and one row per test (Table 4.3's Step, Cube, Roll) when the file has
//! a `test` column.

use crate::docs::{ErrorStatsDoc, TestStatsDoc, ValidationDoc};
use std::fmt::Write;

fn num(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "-".into())
}

fn pct(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.1} %")).unwrap_or_else(|| "-".into())
}

/// The summary of a result's `validation` document.
pub fn summary(v: &ValidationDoc) -> String {
    let mut s = String::new();
    let three_d = matches!(v, ValidationDoc::ThreeD(_));
    let _ = writeln!(
        s,
        "\nvalidation on {} held-out points ({})",
        v.points(),
        if three_d {
            "3D, position error after a rigid alignment fit"
        } else {
            "1D, radial residual"
        }
    );
    let _ = writeln!(
        s,
        "{:<18} {:>10} {:>11} {:>12}",
        "", "nominal", "calibrated", "improvement"
    );
    type Row = (&'static str, Option<f64>, Option<f64>, Option<f64>);
    let rows: Vec<Row> = match v {
        ValidationDoc::ThreeD(v) => {
            let (n, c, imp) = (&v.nominal, &v.calibrated, &v.improvement);
            vec![
                ("RMS mm", Some(n.rms), Some(c.rms), imp.rms),
                ("mean mm", Some(n.stats.mean), Some(c.stats.mean), imp.mean),
                ("max mm", Some(n.stats.max), Some(c.stats.max), imp.max),
                (
                    "std dev mm",
                    Some(n.stats.std_dev),
                    Some(c.stats.std_dev),
                    imp.std_dev,
                ),
            ]
        }
        ValidationDoc::OneD(v) => {
            let (n, c, imp) = (&v.nominal, &v.calibrated, &v.improvement);
            vec![
                ("RMS mm", Some(n.rms), Some(c.rms), imp.rms),
                ("mean |res| mm", Some(n.mean_abs), Some(c.mean_abs), None),
                (
                    "max |res| mm",
                    Some(n.max_abs),
                    Some(c.max_abs),
                    imp.max_abs,
                ),
                ("deviation mm", n.deviation, c.deviation, imp.deviation),
            ]
        }
    };
    for (label, a, b, p) in rows {
        // A number written as null (not finite) reads back as NaN: shown as "-", as before.
        let (a, b) = (a.filter(|x| x.is_finite()), b.filter(|x| x.is_finite()));
        if a.is_none() && b.is_none() {
            continue;
        }
        let _ = writeln!(
            s,
            "{label:<18} {:>10} {:>11} {:>12}",
            num(a, 4),
            num(b, 4),
            pct(p)
        );
    }
    if let ValidationDoc::ThreeD(d) = v
        && let Some(iso) = &d.iso9283
    {
        let _ = writeln!(
            s,
            "ISO 9283 over {} repeated poses ({}): AP mean {} -> {} mm ({}), RP max {} mm",
            iso.calibrated.poses.len(),
            d.iso9283_poses_from.as_deref().unwrap_or("the pose column"),
            num(Some(iso.nominal.ap_mean), 4),
            num(Some(iso.calibrated.ap_mean), 4),
            pct(iso.ap_mean_improvement),
            num(Some(iso.calibrated.rp_max), 4),
        );
    }
    per_test(v.per_test(), &mut s);
    s
}

fn per_test(tests: &[TestStatsDoc], s: &mut String) {
    if tests.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "per test (mm)      points  nominal mean   min    max spread    std  calibrated mean   min    max spread    std  mean better by"
    );
    for t in tests {
        let cols = |m: &ErrorStatsDoc| {
            [m.mean, m.min, m.max, m.spread, m.std_dev]
                .map(|x| num(Some(x), 3))
                .join(" ")
        };
        let _ = writeln!(
            s,
            "{:<18} {:>6}  {:>31}  {:>34}  {:>14}",
            t.test,
            t.points,
            cols(&t.nominal),
            cols(&t.calibrated),
            pct(t.improvement.mean)
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_summary_shows_both_models_and_one_row_per_test() {
        let stats = |m: f64| json!({"count": 9, "mean": m, "min": 0.1, "max": 2.0 * m, "spread": 1.0, "std_dev": 0.2, "rms": m});
        let align = |rms: f64, m: f64| {
            json!({"transform": {"rotation": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                "translation": [0.0, 0.0, 0.0]}, "axis_rms": [rms, rms, rms],
                "axis_rms_base": [rms, rms, rms], "rms": rms, "errors": [], "stats": stats(m)})
        };
        let v: ValidationDoc = serde_json::from_value(json!({
            "kind": "3d", "points": 40,
            "nominal": align(0.9, 0.8),
            "calibrated": align(0.2, 0.185),
            "improvement": {"axis_rms": [null, null, null], "rms": 77.8, "mean": 76.9,
                "max": 76.9, "std_dev": 0.0, "formula": "f"},
            "iso9283": null,
            "per_test": [{"test": "cube", "points": 9, "nominal": stats(0.819),
                          "calibrated": stats(0.185), "improvement": {"rms": null,
                          "mean": 77.41, "max": null, "std_dev": null, "formula": "f"}}],
        }))
        .unwrap();
        let s = summary(&v);
        assert!(s.contains("validation on 40 held-out points"), "{s}");
        assert!(
            s.contains("RMS mm") && s.contains("0.9000") && s.contains("77.8 %"),
            "{s}"
        );
        let cube = s.lines().find(|l| l.starts_with("cube")).expect(&s);
        assert!(
            cube.contains("0.819") && cube.contains("0.185") && cube.contains("77.4 %"),
            "{cube}"
        );
    }
}
