//! The validation summary of `kincal calibrate --validate` as text: nominal against calibrated
//! on the held-out set, and one row per test (Table 4.3's Step, Cube, Roll) when the file has
//! a `test` column.

use serde_json::Value;
use std::fmt::Write;

fn num(v: &Value, digits: usize) -> String {
    v.as_f64()
        .map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "-".into())
}

fn pct(v: &Value) -> String {
    v.as_f64()
        .map(|x| format!("{x:.1} %"))
        .unwrap_or_else(|| "-".into())
}

/// The summary of a result's `validation` document.
pub fn summary(v: &Value) -> String {
    let mut s = String::new();
    let three_d = v["kind"] == "3d";
    let _ = writeln!(
        s,
        "\nvalidation on {} held-out points ({})",
        v["points"],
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
    let (n, c, imp) = (&v["nominal"], &v["calibrated"], &v["improvement"]);
    let rows: Vec<(&str, &Value, &Value, &Value)> = if three_d {
        vec![
            ("RMS mm", &n["rms"], &c["rms"], &imp["rms"]),
            (
                "mean mm",
                &n["stats"]["mean"],
                &c["stats"]["mean"],
                &imp["mean"],
            ),
            (
                "max mm",
                &n["stats"]["max"],
                &c["stats"]["max"],
                &imp["max"],
            ),
            (
                "std dev mm",
                &n["stats"]["std_dev"],
                &c["stats"]["std_dev"],
                &imp["std_dev"],
            ),
        ]
    } else {
        vec![
            ("RMS mm", &n["rms"], &c["rms"], &imp["rms"]),
            (
                "mean |res| mm",
                &n["mean_abs"],
                &c["mean_abs"],
                &Value::Null,
            ),
            (
                "max |res| mm",
                &n["max_abs"],
                &c["max_abs"],
                &imp["max_abs"],
            ),
            (
                "deviation mm",
                &n["deviation"],
                &c["deviation"],
                &imp["deviation"],
            ),
        ]
    };
    for (label, a, b, p) in rows {
        if a.is_null() && b.is_null() {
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
    if let Some(iso) = v.get("iso9283").filter(|i| i.is_object()) {
        let _ = writeln!(
            s,
            "ISO 9283 over {} repeated poses ({}): AP mean {} -> {} mm ({}), RP max {} mm",
            iso["calibrated"]["poses"].as_array().map_or(0, Vec::len),
            v["iso9283_poses_from"]
                .as_str()
                .unwrap_or("the pose column"),
            num(&iso["nominal"]["ap_mean"], 4),
            num(&iso["calibrated"]["ap_mean"], 4),
            pct(&iso["ap_mean_improvement"]),
            num(&iso["calibrated"]["rp_max"], 4),
        );
    }
    per_test(v, &mut s);
    s
}

fn per_test(v: &Value, s: &mut String) {
    let Some(tests) = v["per_test"].as_array().filter(|t| !t.is_empty()) else {
        return;
    };
    let _ = writeln!(
        s,
        "per test (mm)      points  nominal mean   min    max spread    std  calibrated mean   min    max spread    std  mean better by"
    );
    for t in tests {
        let cols = |m: &Value| {
            ["mean", "min", "max", "spread", "std_dev"]
                .map(|k| num(&m[k], 3))
                .join(" ")
        };
        let _ = writeln!(
            s,
            "{:<18} {:>6}  {:>31}  {:>34}  {:>14}",
            t["test"].as_str().unwrap_or(""),
            t["points"],
            cols(&t["nominal"]),
            cols(&t["calibrated"]),
            pct(&t["improvement"]["mean"])
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_summary_shows_both_models_and_one_row_per_test() {
        let stats =
            |m: f64| json!({"mean": m, "min": 0.1, "max": 2.0 * m, "spread": 1.0, "std_dev": 0.2});
        let v = json!({
            "kind": "3d", "points": 40,
            "nominal": {"rms": 0.9, "stats": stats(0.8)},
            "calibrated": {"rms": 0.2, "stats": stats(0.185)},
            "improvement": {"rms": 77.8, "mean": 76.9, "max": 76.9, "std_dev": 0.0},
            "per_test": [{"test": "cube", "points": 9, "nominal": stats(0.819),
                          "calibrated": stats(0.185), "improvement": {"mean": 77.41}}],
        });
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
