//! A printable HTML report of one job: robot, data, model, chapter 4's tables, SVG plots and the
//! validation. Inline SVG, no scripts, no inline style: the look comes from [`REPORT_CSS`], which
//! the server serves at `/api/report.css` and the page links relatively.

use serde_json::Value;
use std::fmt::Write;

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn num(v: &Value, digits: usize) -> String {
    match v.as_f64() {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "—".into(),
    }
}

fn text(v: &Value) -> String {
    match v {
        Value::String(s) => esc(s),
        Value::Null => "—".into(),
        other => esc(&other.to_string()),
    }
}

/// The report's stylesheet (served at `/api/report.css`).
pub const REPORT_CSS: &str = "body{font:14px/1.45 system-ui,sans-serif;max-width:900px;margin:2em auto;padding:0 1em;color:#222}\
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}\
td:first-child,th:first-child{text-align:left}tr.flagged{background:#fde2e0}figure{margin:1em 0}\
svg{width:100%;max-width:560px;height:auto;border:1px solid #eee}.note{color:#666;font-size:12px}\
@media print{body{margin:0}figure{break-inside:avoid}}\n";

const W: f64 = 560.0;
const H: f64 = 200.0;
const PAD: f64 = 40.0;

/// A polyline plot of one or two series; `log` plots log10 of positive values.
pub fn svg_lines(title: &str, series: &[(&str, &str, Vec<f64>)], log: bool) -> String {
    let tr = |v: f64| if log { v.max(1e-300).log10() } else { v };
    let all: Vec<f64> = series
        .iter()
        .flat_map(|s| s.2.iter().map(|v| tr(*v)))
        .filter(|v| v.is_finite())
        .collect();
    let n = series.iter().map(|s| s.2.len()).max().unwrap_or(0);
    let mut out = format!(
        "<figure><svg viewBox=\"0 0 {W} {H}\" width=\"{W}\" height=\"{H}\" role=\"img\" aria-label=\"{}\">",
        esc(title)
    );
    if all.is_empty() || n == 0 {
        out += "<text x=\"20\" y=\"100\">no data</text></svg></figure>";
        return out;
    }
    let (lo, hi) = all
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(*v), b.max(*v))
        });
    let span = if hi > lo { hi - lo } else { 1.0 };
    let x = |i: usize| PAD + (W - 2.0 * PAD) * i as f64 / (n.max(2) - 1) as f64;
    let y = |v: f64| H - PAD + -(H - 2.0 * PAD) * (tr(v) - lo) / span;
    let _ = write!(
        out,
        "<line x1=\"{PAD}\" y1=\"{}\" x2=\"{}\" y2=\"{}\" stroke=\"#888\"/>",
        H - PAD,
        W - PAD,
        H - PAD
    );
    let _ = write!(
        out,
        "<line x1=\"{PAD}\" y1=\"{PAD}\" x2=\"{PAD}\" y2=\"{}\" stroke=\"#888\"/>",
        H - PAD
    );
    let label = |v: f64| {
        if log {
            format!("1e{v:.0}")
        } else {
            format!("{v:.3}")
        }
    };
    let _ = write!(
        out,
        "<text x=\"2\" y=\"{}\" font-size=\"10\">{}</text>",
        PAD,
        label(hi)
    );
    let _ = write!(
        out,
        "<text x=\"2\" y=\"{}\" font-size=\"10\">{}</text>",
        H - PAD,
        label(lo)
    );
    for (name, colour, vals) in series {
        let pts: Vec<String> = vals
            .iter()
            .enumerate()
            .filter(|(_, v)| tr(**v).is_finite())
            .map(|(i, v)| format!("{:.1},{:.1}", x(i), y(*v)))
            .collect();
        let _ = write!(
            out,
            "<polyline fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.5\" points=\"{}\"><title>{}</title></polyline>",
            pts.join(" "),
            esc(name)
        );
    }
    let legend: Vec<String> = series
        .iter()
        .map(|(n, c, _)| format!("<tspan fill=\"{c}\">■ {}</tspan>", esc(n)))
        .collect();
    let _ = write!(
        out,
        "<text x=\"{PAD}\" y=\"16\" font-size=\"12\">{} {}</text></svg><figcaption>{}</figcaption></figure>",
        esc(title),
        legend.join(" "),
        esc(title)
    );
    out
}

/// A bar chart of labelled values (log scale), marking `flagged` bars.
pub fn svg_bars(title: &str, bars: &[(String, f64, bool)]) -> String {
    let mut out = format!(
        "<figure><svg viewBox=\"0 0 {W} {H}\" width=\"{W}\" height=\"{H}\" role=\"img\" aria-label=\"{}\">",
        esc(title)
    );
    let vals: Vec<f64> = bars.iter().map(|b| b.1.max(1e-12).log10()).collect();
    let lo = vals.iter().cloned().fold(f64::INFINITY, f64::min).min(-6.0);
    let hi = vals
        .iter()
        .cloned()
        .fold(f64::NEG_INFINITY, f64::max)
        .max(lo + 1.0);
    let bw = (W - 2.0 * PAD) / bars.len().max(1) as f64;
    for (i, (name, _, flagged)) in bars.iter().enumerate() {
        let h = (H - 2.0 * PAD) * (vals[i] - lo) / (hi - lo);
        let colour = if *flagged { "#c0392b" } else { "#2e86c1" };
        let x = PAD + bw * i as f64;
        let _ = write!(
            out,
            "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"{colour}\"><title>{}: {:.3e}</title></rect>",
            x + 2.0,
            H - PAD - h,
            bw - 4.0,
            h,
            esc(name),
            bars[i].1
        );
        let _ = write!(
            out,
            "<text x=\"{:.1}\" y=\"{}\" font-size=\"9\" transform=\"rotate(45 {:.1} {})\">{}</text>",
            x + 4.0,
            H - PAD + 10.0,
            x + 4.0,
            H - PAD + 10.0,
            esc(name)
        );
    }
    let _ = write!(
        out,
        "<text x=\"{PAD}\" y=\"16\" font-size=\"12\">{} (log10 scale)</text></svg><figcaption>{}</figcaption></figure>",
        esc(title),
        esc(title)
    );
    out
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .map(|a| a.iter().filter_map(Value::as_f64).collect())
        .unwrap_or_default()
}

/// What `model: auto` tried: each candidate's cross-validated RMS, the choice and why.
fn auto_section(a: &Value, out: &mut String) {
    if !a.is_object() {
        return;
    }
    let _ = write!(
        out,
        "<h3>Model auto</h3><p>{}</p><table id=\"auto\"><tr><th>Candidate</th><th>Unknowns</th><th>CV RMS mm</th><th>Note</th></tr>",
        text(&a["reason"])
    );
    for c in a["candidates"].as_array().into_iter().flatten() {
        let chosen = c["name"] == a["chosen"];
        let _ = write!(
            out,
            "<tr><td>{}{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            text(&c["name"]),
            if chosen { " (chosen)" } else { "" },
            text(&c["unknowns"]),
            num(&c["cv_rms_mm"], 4),
            if c["note"].is_null() {
                String::new()
            } else {
                text(&c["note"])
            }
        );
    }
    out.push_str("</table>");
    for w in a["widened_bounds"].as_array().into_iter().flatten() {
        let _ = write!(
            out,
            "<p>Widened the bound of {}: ±{} → ±{} {}.</p>",
            text(&w["name"]),
            num(&w["from"], 3),
            num(&w["to"], 3),
            text(&w["unit"])
        );
    }
    if let Some(b) = a.get("below_points_rule").filter(|b| b.is_object()) {
        let _ = write!(
            out,
            "<p>{} poses for {} unknowns: {} short of the twice-the-unknowns rule (§4.3), accepted by cross-validation.</p>",
            text(&b["poses"]),
            text(&b["unknowns"]),
            text(&b["short_by"])
        );
    }
}

fn stage2_section(r: &Value, out: &mut String) {
    out.push_str("<h2>Stage 2: identified parameters</h2><table><tr><th>Parameter</th><th>Nominal</th><th>Estimate</th><th>Delta</th><th>Std. error</th><th>Bound</th></tr>");
    for p in r["parameters"].as_array().into_iter().flatten() {
        let _ = write!(
            out,
            "<tr><td>{} in {}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            text(&p["name"]),
            text(&p["unit"]),
            num(&p["nominal"], 3),
            num(&p["estimate"], 3),
            num(&p["delta"], 3),
            num(&p["std_error"], 4),
            if p["at_bound"] == true {
                "at bound"
            } else {
                ""
            }
        );
    }
    out.push_str("</table>");
    auto_section(&r["auto"], out);
    let _ = write!(
        out,
        "<p>Residual RMS {} → {} mm, largest {} → {} mm. {} iterations, {} evaluations, termination: {}.</p>",
        num(&r["rms_before_mm"], 4),
        num(&r["rms_after_mm"], 4),
        num(&r["max_before_mm"], 4),
        num(&r["max_after_mm"], 4),
        text(&r["iterations"]),
        text(&r["evaluations"]),
        text(&r["termination"])
    );
    if r.get("encoder").is_some() {
        let e = &r["encoder"];
        let _ = write!(
            out,
            "<p>Encoder at ({}, {}, {}) mm.</p>",
            num(&e["x"], 3),
            num(&e["y"], 3),
            num(&e["z"], 3)
        );
    }
    out.push_str(&svg_lines(
        "Cost per iteration (mm², log scale)",
        &[("cost", "#2e86c1", floats(&r["cost_history"]))],
        true,
    ));
    out.push_str(&svg_lines(
        "Residual of each point (mm, log scale)",
        &[
            ("before", "#c0392b", floats(&r["point_residuals_before_mm"])),
            ("after", "#27ae60", floats(&r["point_residuals_after_mm"])),
        ],
        true,
    ));
    outlier_section(r, out);
    robot_section(&r["calibrated_robot"], out);
    if let Some(v) = r.get("validation") {
        validation_section(v, out);
    }
}

/// The outlier screen's suspects, and what dropping them changed.
fn outlier_section(r: &Value, out: &mut String) {
    let Some(list) = r["outliers"].as_array() else {
        return;
    };
    let scr = &r["outlier_screen"];
    let _ = write!(
        out,
        "<h2>Outliers</h2><p>{}. Threshold {} mm.</p>",
        text(&scr["rule"]),
        num(&scr["threshold_mm"], 4)
    );
    if list.is_empty() {
        out.push_str("<p>No row is suspect.</p>");
        return;
    }
    out.push_str(
        "<table id=\"outliers\"><tr><th>Line</th><th>Residual, mm</th><th>Extent</th></tr>",
    );
    for o in list {
        let _ = write!(
            out,
            "<tr><td>{}</td><td>{}</td><td>{}</td></tr>",
            text(&o["line"]),
            num(&o["residual_mm"], 4),
            if o["whole_pose"] == true {
                "every reading of its pose"
            } else {
                ""
            }
        );
    }
    out.push_str("</table>");
    let first = &scr["first_fit"];
    if !first.is_null() {
        let _ = write!(
            out,
            "<p>Dropped lines {}: residual RMS {} mm on {} points before, {} mm on {} after; validation RMS {} → {} mm.</p>",
            text(&r["dropped_lines"]),
            num(&first["rms_after_mm"], 4),
            text(&first["points"]),
            num(&r["rms_after_mm"], 4),
            text(&r["points"]),
            num(&first["validation_rms_mm"], 4),
            num(&r["validation"]["calibrated"]["rms"], 4)
        );
        out.push_str("<table><tr><th>Parameter</th><th>First fit</th><th>Refit</th><th>Change</th><th>In std. errors</th></tr>");
        for c in first["changes"].as_array().into_iter().flatten() {
            let _ = write!(
                out,
                "<tr><td>{} in {}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                text(&c["name"]),
                text(&c["unit"]),
                num(&c["first_fit"], 4),
                num(&c["refit"], 4),
                num(&c["change"], 4),
                num(&c["change_in_std_errors"], 2)
            );
        }
        out.push_str("</table>");
    }
}

/// The calibrated DH table, as a controller would take it.
fn robot_section(spec: &Value, out: &mut String) {
    let Some(rows) = spec["joints"].as_array() else {
        return;
    };
    out.push_str("<h2>Calibrated DH table</h2><table><tr><th>Link</th><th>d mm</th><th>a mm</th><th>α deg</th><th>θ offset deg</th></tr>");
    for (i, j) in rows.iter().enumerate() {
        let _ = write!(
            out,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            i + 1,
            num(&j["d"], 3),
            num(&j["a"], 3),
            num(&j["alpha"], 3),
            num(&j["theta"], 3)
        );
    }
    let t = &spec["tool"];
    let _ = write!(
        out,
        "</table><p>Tool x {} y {} z {} mm, rx {} ry {} rz {} deg.</p>",
        num(&t["x"], 3),
        num(&t["y"], 3),
        num(&t["z"], 3),
        num(&t["rx"], 3),
        num(&t["ry"], 3),
        num(&t["rz"], 3)
    );
    if let Some(ts) = spec["targets"].as_array() {
        for (k, t) in ts.iter().enumerate() {
            let _ = write!(
                out,
                "<p>Target {} (tool{}_x, tool{}_y, tool{}_z): x {} y {} z {} mm.</p>",
                k + 2,
                k + 2,
                k + 2,
                k + 2,
                num(&t["x"], 3),
                num(&t["y"], 3),
                num(&t["z"], 3)
            );
        }
    }
}

fn validation_section(v: &Value, out: &mut String) {
    let _ = write!(
        out,
        "<h2>Validation on {} held-out points</h2>",
        text(&v["points"])
    );
    out.push_str(
        "<table><tr><th>Statistic</th><th>Nominal</th><th>Calibrated</th><th>Improvement</th></tr>",
    );
    let imp = &v["improvement"];
    if v["kind"] == "3d" {
        for (k, axis) in ["ΔX", "ΔY", "ΔZ"].iter().enumerate() {
            let _ = write!(
                out,
                "<tr><td>{axis} RMS (alignment) mm</td><td>{}</td><td>{}</td><td>{} %</td></tr>",
                num(&v["nominal"]["axis_rms"][k], 4),
                num(&v["calibrated"]["axis_rms"][k], 4),
                num(&imp["axis_rms"][k], 2)
            );
        }
        for (key, label) in [
            ("mean", "Mean error"),
            ("min", "Minimum error"),
            ("max", "Maximum error"),
            ("spread", "Spread"),
            ("std_dev", "Standard deviation"),
        ] {
            let _ = write!(
                out,
                "<tr><td>{label} mm</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                num(&v["nominal"]["stats"][key], 4),
                num(&v["calibrated"]["stats"][key], 4),
                imp.get(key)
                    .map(|x| format!("{} %", num(x, 2)))
                    .unwrap_or_default()
            );
        }
    } else {
        for (key, label) in [
            ("deviation", "Deviation"),
            ("rms", "Radial RMS"),
            ("max_abs", "Largest radial residual"),
        ] {
            let _ = write!(
                out,
                "<tr><td>{label} mm</td><td>{}</td><td>{}</td><td>{} %</td></tr>",
                num(&v["nominal"][key], 4),
                num(&v["calibrated"][key], 4),
                num(&imp[key], 2)
            );
        }
    }
    let _ = write!(
        out,
        "</table><p class=\"note\">{}</p>",
        text(&imp["formula"])
    );
    per_test_section(v, out);
}

/// Table 4.3's "Performance Analysis": one block of rows per validation test.
fn per_test_section(v: &Value, out: &mut String) {
    let Some(tests) = v["per_test"].as_array().filter(|t| !t.is_empty()) else {
        return;
    };
    out.push_str(
        "<h3>Validation per test</h3><table><tr><th>Test</th><th>Nominal</th><th>Calibrated</th><th>Improvement</th></tr>",
    );
    for t in tests {
        let _ = write!(
            out,
            "<tr><th colspan=\"4\">{} ({} points)</th></tr>",
            text(&t["test"]),
            text(&t["points"])
        );
        for (key, label) in [
            ("mean", "Mean error"),
            ("min", "Minimum error"),
            ("max", "Maximum error"),
            ("spread", "Spread"),
            ("std_dev", "Standard deviation"),
        ] {
            let imp = t["improvement"]
                .get(key)
                .filter(|x| !x.is_null())
                .map(|x| format!("{} %", num(x, 2)))
                .unwrap_or_default();
            let _ = write!(
                out,
                "<tr><td>{label} mm</td><td>{}</td><td>{}</td><td>{imp}</td></tr>",
                num(&t["nominal"][key], 3),
                num(&t["calibrated"][key], 3),
            );
        }
    }
    out.push_str("</table>");
}

fn stage1_section(r: &Value, out: &mut String) {
    out.push_str("<h2>Stage 1: relevance assessment</h2><table><tr><th>Parameter</th><th>Nominal</th><th>Mean</th><th>Variance</th><th>Min</th><th>Max</th></tr>");
    let mut bars = Vec::new();
    for p in r["parameters"].as_array().into_iter().flatten() {
        let flagged = p["flagged"] == true;
        let _ = write!(
            out,
            "<tr{}><td>{} in {}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            if flagged { " class=\"flagged\"" } else { "" },
            text(&p["name"]),
            text(&p["unit"]),
            num(&p["nominal"], 3),
            num(&p["mean"], 3),
            num(&p["variance"], 3),
            num(&p["min"], 3),
            num(&p["max"], 3)
        );
        bars.push((
            p["name"].as_str().unwrap_or("").to_string(),
            p["variance"].as_f64().unwrap_or(0.0),
            flagged,
        ));
    }
    out.push_str("</table>");
    let id = &r["identifiability"];
    let _ = write!(
        out,
        "<p>Flagged (variance above {}): {}. Jacobian rank {}, condition number {}; unidentifiable: {}; dependent groups: {}; recommended: {}.</p>",
        num(&r["threshold"], 3),
        text(&r["flagged"]),
        text(&id["rank"]),
        num(&id["condition_number"], 1),
        text(&id["unidentifiable"]),
        text(&id["dependent_groups"]),
        text(&id["recommended"])
    );
    out.push_str(&svg_bars(
        "Variance of each parameter across the starts",
        &bars,
    ));
}

/// The report page for a job document (`{"id","status","request","result",...}`).
pub fn job_report(job: &Value) -> String {
    let r = &job["result"];
    let mut out = String::from(
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><meta name=\"viewport\" content=\"width=device-width\">",
    );
    let _ = write!(out, "<title>kincal report {}</title>", text(&job["id"]));
    // No inline style: the page is served under a CSP without 'unsafe-inline'. Saved on its own
    // it stays readable (plain tables; the plots keep their size and colours as attributes).
    out.push_str("<link rel=\"stylesheet\" href=\"../../report.css\"></head><body><main>");
    let _ = write!(out, "<h1>Calibration report: {}</h1>", text(&r["robot"]));
    let req = &job["request"];
    let _ = write!(
        out,
        "<p>Job {} — status {} — created {} — finished {}.</p>",
        text(&job["id"]),
        text(&job["status"]),
        text(&job["created_at"]),
        text(&job["finished_at"])
    );
    let _ = write!(
        out,
        "<p>Method {} on {} points; model {}; parameters {}; solver {}; bounds {}.</p>",
        text(&r["method"]),
        text(&r["points"]),
        text(&req["model"]),
        text(&req["params"]),
        text(&r["solver"]),
        text(&r["bounds"])
    );
    match r["stage"].as_str() {
        Some("assess") => stage1_section(r, &mut out),
        Some(_) => stage2_section(r, &mut out),
        None => {
            let _ = write!(out, "<p>No result yet. {}</p>", text(&job["error"]));
        }
    }
    out.push_str(
        "<p class=\"note\">Units: mm and degrees. Generated by kincal.</p></main></body></html>",
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn the_report_lists_auto_candidates_and_the_choice() {
        let job = json!({"id": 2, "status": "succeeded", "request": {"model": "auto"},
            "result": {"stage": "identify", "parameters": [], "auto": {
                "chosen": "dh-", "reason": "dh- <is> the smallest",
                "candidates": [{"name": "dh-", "unknowns": 10, "cv_rms_mm": 0.1126, "note": null},
                               {"name": "pivot-3", "unknowns": 3, "cv_rms_mm": null, "note": "fold 2: rank"}],
                "widened_bounds": [{"name": "a2", "unit": "mm", "from": 0.4, "to": 0.8}],
                "below_points_rule": {"poses": 24, "unknowns": 19, "short_by": 14}}}});
        let html = job_report(&job);
        assert!(html.contains("dh- &lt;is&gt; the smallest"), "{html}");
        assert!(
            html.contains("<td>dh- (chosen)</td><td>10</td><td>0.1126</td>"),
            "{html}"
        );
        assert!(html.contains("<td>pivot-3</td><td>3</td><td>—</td><td>fold 2: rank</td>"));
        assert!(html.contains("Widened the bound of a2: ±0.400 → ±0.800 mm."));
        assert!(html.contains("24 poses for 19 unknowns: 14 short"));
    }

    #[test]
    fn the_report_escapes_text_and_draws_the_plots() {
        let job = json!({"id": "j<1>", "status": "succeeded", "request": {"model": "dh-"},
            "result": {"stage": "identify", "robot": "HP20D", "parameters": [{"name": "a1", "unit": "mm", "nominal": 150.0, "estimate": 149.9, "delta": -0.1, "std_error": 0.01, "at_bound": false}],
            "cost_history": [10.0, 0.1, 0.001], "point_residuals_before_mm": [1.0, 2.0], "point_residuals_after_mm": [0.1, 0.2]}});
        let html = job_report(&job);
        assert!(html.contains("j&lt;1&gt;"));
        assert_eq!(html.matches("<svg").count(), 2);
        assert!(html.contains("149.900"));
    }

    #[test]
    fn the_report_has_no_inline_style_or_script_and_links_its_stylesheet() {
        let job = json!({"id": 3, "status": "succeeded", "request": {"model": "dh-"},
            "result": {"stage": "assess", "robot": "HP20D", "threshold": 0.1,
            "parameters": [{"name": "a1", "nominal": 150.0, "mean": 150.0, "variance": 0.5, "min": 149.0, "max": 151.0, "flagged": true}],
            "cost_history": [10.0, 0.1], "point_residuals_before_mm": [1.0], "point_residuals_after_mm": [0.1]}});
        let html = job_report(&job);
        for bad in ["<style", "style=", "<script", "javascript:"] {
            assert!(!html.contains(bad), "the report contains {bad:?}: {html}");
        }
        let handler = html.split(" on").skip(1).find(|rest| {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_ascii_alphabetic())
                .collect();
            !name.is_empty() && rest[name.len()..].starts_with('=')
        });
        assert!(handler.is_none(), "an inline event handler: on{handler:?}");
        assert!(html.contains("<link rel=\"stylesheet\" href=\"../../report.css\">"));
        assert!(html.contains("<tr class=\"flagged\">"), "{html}");
        assert!(REPORT_CSS.contains("tr.flagged{background:#fde2e0}"));
        assert!(html.contains("width=\"560\" height=\"200\""), "{html}");
    }

    #[test]
    fn the_report_gives_each_validation_test_its_rows() {
        let st =
            |m: f64| json!({"mean": m, "min": 0.01, "max": 0.5, "spread": 0.49, "std_dev": 0.1});
        let v = json!({"kind": "3d", "points": 49, "nominal": {}, "calibrated": {}, "improvement": {},
            "per_test": [{"test": "<step>", "points": 40, "nominal": st(0.237), "calibrated": st(0.043),
                          "improvement": {"mean": 81.86}}]});
        let mut out = String::new();
        validation_section(&v, &mut out);
        assert!(out.contains("&lt;step&gt; (40 points)"), "{out}");
        assert!(
            out.contains("<td>Mean error mm</td><td>0.237</td><td>0.043</td><td>81.86 %</td>"),
            "{out}"
        );
    }

    #[test]
    fn the_report_lists_the_outliers_and_the_refit() {
        let job = json!({"id": 1, "status": "succeeded", "request": {},
            "result": {"stage": "identify", "parameters": [], "rms_after_mm": 0.08, "points": 559,
            "outliers": [{"line": 74, "residual_mm": 2.5, "whole_pose": false}], "dropped_lines": [74],
            "outlier_screen": {"rule": "median + 6 robust sigmas", "threshold_mm": 0.43,
                "first_fit": {"rms_after_mm": 0.19, "points": 564, "changes": [{"name": "a2", "unit": "mm", "first_fit": 1.0, "refit": 1.1, "change": 0.1, "change_in_std_errors": 2.0}]}}}});
        let html = job_report(&job);
        assert!(
            html.contains("<table id=\"outliers\"><tr><th>Line</th>"),
            "{html}"
        );
        assert!(html.contains("<td>74</td><td>2.5000</td>"));
        assert!(html.contains("Dropped lines [74]: residual RMS 0.1900 mm on 564 points before, 0.0800 mm on 559 after"));
        assert!(html.contains("<td>a2 in mm</td><td>1.0000</td><td>1.1000</td>"));
    }
}
