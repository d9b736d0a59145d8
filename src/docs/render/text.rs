//! The documents as text: the tables printed without `--json`, in the manner of Tables 3.6
//! and 4.1, the validation summary of `--validate` (nominal against calibrated on the held-out
//! set, one row per test as in Table 4.3), and the pose plan. The tables come from
//! `docs::table`; this file lays them out in columns, more tersely than the report (fewer
//! decimals in places, a subset of the statistics). Units: mm and degrees.

use crate::docs::plan::PlanDoc;
use crate::docs::table::{self, Cell, Flag, StatKind, Table};
use crate::docs::{AutoDoc, OutlierScreen, ResultDoc, Stage1Doc, Stage2Doc, TestStatsDoc};
use crate::docs::{Correlated, FirstFit, ValidationDoc};
use std::fmt::Write;

fn f(v: f64) -> String {
    fo(Some(v), 3)
}

fn fo(v: Option<f64>, digits: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.digits$}"),
        _ => "-".into(),
    }
}

/// A list of names as JSON (`["a1","a2"]`), as the table has always shown it.
fn names<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

/// A cell as text; a number with the report's decimals, `-` where there is none.
fn cell(c: &Cell) -> String {
    match c {
        Cell::Text(t) => t.clone(),
        Cell::Param { name, unit } => format!("{name} in {unit}"),
        Cell::Count(n) => n.to_string(),
        Cell::Num(v, digits) => fo(*v, *digits),
        Cell::Blank => String::new(),
    }
}

/// A number cell with `digits` decimals instead of the report's.
fn cell_at(c: &Cell, digits: usize) -> String {
    match c {
        Cell::Num(v, _) => fo(*v, digits),
        c => cell(c),
    }
}

/// A parameter cell as `a1 mm`.
fn short_param(c: &Cell) -> String {
    match c {
        Cell::Param { name, unit } => format!("{name} {unit}"),
        c => cell(c),
    }
}

/// A trailing cell: `  (text)` (`paren`) or `  text`, nothing when blank.
fn tail(c: &Cell, paren: bool) -> String {
    match (c, paren) {
        (Cell::Blank, _) => String::new(),
        (c, true) => format!("  ({})", cell(c)),
        (c, false) => format!("  {}", cell(c)),
    }
}

/// A readable table of a result document (either stage).
pub fn table(doc: &ResultDoc) -> String {
    let mut s = String::new();
    match doc {
        ResultDoc::Assess(d) => stage1_table(d, &mut s),
        ResultDoc::Identify(d) => stage2_table(d, &mut s),
    }
    s
}

fn stage1_table(d: &Stage1Doc, s: &mut String) {
    let _ = writeln!(
        s,
        "Stage 1 assessment SA-TR of {} ({} method)",
        d.robot, d.method
    );
    let _ = writeln!(
        s,
        "{:<10} {:>12} {:>12} {:>10}  flag",
        "parameter", "nominal", "mean", "variance"
    );
    for r in table::spreads(d).rows {
        let c = &r.cells;
        let _ = writeln!(
            s,
            "{:<10} {:>12} {:>12} {:>10}  {}",
            short_param(&c[0]),
            cell(&c[1]),
            cell(&c[2]),
            cell(&c[3]),
            if r.flag == Some(Flag::Flagged) {
                "FLAGGED"
            } else {
                ""
            }
        );
    }
    let id = &d.identifiability;
    let _ = writeln!(s, "dependent groups: {}", names(&id.dependent_groups));
    let _ = writeln!(s, "unidentifiable:   {}", names(&id.unidentifiable));
    let _ = writeln!(s, "recommended:      {}", names(&id.recommended));
    correlated_lines(&id.correlated, s);
    let _ = writeln!(s, "elapsed {} ms", f(d.elapsed_ms));
}

/// The strongly correlated pairs, in words.
fn correlated_lines(pairs: &[Correlated], s: &mut String) {
    if pairs.is_empty() {
        return;
    }
    let list: Vec<String> = pairs
        .iter()
        .map(|c| format!("{} ~ {} ({:+.2})", c.a, c.b, c.rho))
        .collect();
    let _ = writeln!(
        s,
        "strongly correlated (|rho| >= 0.9, the data tell each pair apart only weakly; their combination is well determined): {}",
        list.join(", ")
    );
}

fn stage2_table(d: &Stage2Doc, s: &mut String) {
    let _ = writeln!(
        s,
        "Stage 2 calibration {} of {} ({} method)",
        d.solver, d.robot, d.method
    );
    estimates(&table::estimates(d), s);
    correlated_lines(&d.correlated, s);
    if let Some(fr) = &d.frame {
        let vals: Vec<String> = fr
            .values
            .iter()
            .map(|v| format!("{} {}", v.name, f(v.value)))
            .collect();
        let _ = writeln!(s, "device frame: {} (mm, deg)", vals.join(", "));
    }
    if let Some(a) = &d.auto {
        auto_lines(a, s);
    }
    if let Some(e) = &d.encoder {
        let _ = writeln!(s, "encoder at ({}, {}, {}) mm", f(e.x), f(e.y), f(e.z));
    }
    if let Some(scr) = &d.outlier_screen {
        outlier_lines(d, scr, s);
    }
    if let Some(l) = super::orientation::fit_line(d) {
        let _ = writeln!(s, "{l}");
    }
    let _ = writeln!(
        s,
        "residual RMS {} -> {} mm, max {} -> {} mm; {} iterations, {} ({})",
        f(d.rms_before_mm),
        f(d.rms_after_mm),
        f(d.max_before_mm),
        f(d.max_after_mm),
        d.iterations,
        d.termination,
        if d.converged {
            "converged"
        } else {
            "NOT converged"
        }
    );
    let _ = writeln!(s, "elapsed {} ms", f(d.elapsed_ms));
}

fn estimates(t: &Table, s: &mut String) {
    let _ = writeln!(
        s,
        "{:<14} {:>11} {:>11} {:>9} {:>9}",
        "parameter", "nominal", "estimate", "delta", "std err"
    );
    for r in &t.rows {
        let c = &r.cells;
        let _ = writeln!(
            s,
            "{:<14} {:>11} {:>11} {:>9} {:>9}{}",
            cell(&c[0]),
            cell(&c[1]),
            cell(&c[2]),
            cell(&c[3]),
            cell(&c[4]),
            tail(&c[5], false)
        );
    }
}

/// What `model: auto` tried: the candidates, widened bounds and the points rule.
fn auto_lines(a: &AutoDoc, s: &mut String) {
    let _ = writeln!(s, "model auto: {}", a.reason);
    let _ = writeln!(
        s,
        "  {:<14} {:>8} {:>12}",
        "candidate", "unknowns", "cv RMS mm"
    );
    for r in table::candidates(a).rows {
        let c = &r.cells;
        let _ = writeln!(
            s,
            "  {:<14} {:>8} {:>12}{}",
            cell(&c[0]),
            cell(&c[1]),
            cell(&c[2]),
            tail(&c[3], true)
        );
    }
    for w in &a.widened_bounds {
        let _ = writeln!(
            s,
            "  widened the bound of {}: +-{} -> +-{} {}",
            w.name,
            f(w.from),
            f(w.to),
            w.unit
        );
    }
    if let Some(b) = &a.below_points_rule {
        let _ = writeln!(
            s,
            "  {} poses for {} unknowns: {} short of the twice-the-unknowns rule, accepted by cross-validation",
            b.poses, b.unknowns, b.short_by
        );
    }
}

/// The outlier screen's suspects and, after `--drop-outliers`, the fit before and after.
fn outlier_lines(d: &Stage2Doc, scr: &OutlierScreen, s: &mut String) {
    let list = &d.outliers;
    if list.is_empty() {
        let _ = writeln!(
            s,
            "outliers: none (threshold {} mm)",
            fo(scr.threshold_mm, 3)
        );
        return;
    }
    let _ = writeln!(
        s,
        "outliers: {} suspected rows, residual above {} mm (median {} + {} x robust sigma {}):",
        list.len(),
        fo(scr.threshold_mm, 3),
        fo(scr.median_mm, 3),
        names(&scr.k),
        fo(scr.scale_mm, 3)
    );
    for o in list {
        let target = match &o.target {
            Some(t) => format!("  target {t}"),
            None => String::new(),
        };
        let _ = writeln!(
            s,
            "  line {:>6}{target}  residual {} mm{}",
            o.line.to_string(),
            f(o.residual_mm),
            if o.whole_pose {
                "  (every reading of this pose)"
            } else {
                ""
            }
        );
    }
    match &scr.first_fit {
        Some(first) => refit_lines(d, first, s),
        None => {
            let _ = writeln!(s, "  (--drop-outliers refits without them)");
        }
    }
}

/// After `--drop-outliers`: the fit with every row against the refit, and what moved.
fn refit_lines(d: &Stage2Doc, first: &FirstFit, s: &mut String) {
    let _ = writeln!(
        s,
        "dropped lines {}: residual RMS {} mm on {} points -> {} mm on {}",
        names(&d.dropped_lines),
        f(first.rms_after_mm),
        first.points,
        f(d.rms_after_mm),
        d.points
    );
    if let (Some(a), Some(b)) = (
        first.validation_rms_mm,
        d.validation.as_ref().map(|v| v.calibrated_rms()),
    ) {
        let _ = writeln!(s, "validation RMS {a:.4} -> {b:.4} mm");
    }
    let _ = writeln!(
        s,
        "  {:<14} {:>11} {:>11} {:>9} {:>8}",
        "parameter", "first fit", "refit", "change", "in SE"
    );
    for r in table::changes(first).rows {
        let c = &r.cells;
        let _ = writeln!(
            s,
            "  {:<14} {:>11} {:>11} {:>9} {:>8}",
            short_param(&c[0]),
            cell_at(&c[1], 3),
            cell_at(&c[2], 3),
            cell(&c[3]),
            cell(&c[4]),
        );
    }
}

fn num(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "-".into())
}

fn pct(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.1} %")).unwrap_or_else(|| "-".into())
}

/// The summary's rows: which statistics it shows, in what order, under what label.
fn summary_row(kind: StatKind) -> Option<(u8, &'static str)> {
    Some(match kind {
        StatKind::Rms | StatKind::RadialRms => (0, "RMS mm"),
        StatKind::Mean => (1, "mean mm"),
        StatKind::MeanAbs => (1, "mean |res| mm"),
        StatKind::Max => (2, "max mm"),
        StatKind::MaxAbs => (2, "max |res| mm"),
        StatKind::StdDev => (3, "std dev mm"),
        StatKind::Deviation => (4, "deviation mm"),
        StatKind::AxisRms(_) | StatKind::Min | StatKind::Spread => return None,
    })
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
    let mut rows: Vec<_> = table::validation(v)
        .into_iter()
        .filter_map(|st| summary_row(st.kind).map(|(order, label)| (order, label, st)))
        .collect();
    rows.sort_by_key(|r| r.0);
    for (_, label, st) in rows {
        // A number that is not finite is shown as "-", and a row with neither is left out.
        let finite = |x: &f64| x.is_finite();
        let (a, b) = (st.nominal.filter(finite), st.calibrated.filter(finite));
        if a.is_none() && b.is_none() {
            continue;
        }
        let _ = writeln!(
            s,
            "{label:<18} {:>10} {:>11} {:>12}",
            num(a, 4),
            num(b, 4),
            pct(st.improvement.flatten())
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
    for l in super::orientation::validation_lines(v) {
        let _ = writeln!(s, "{l}");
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
        let stats = table::test_stats(t);
        let cols = |side: fn(&table::Stat) -> Option<f64>| {
            stats
                .iter()
                .map(|st| num(side(st), 3))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let mean = stats.iter().find(|st| st.kind == StatKind::Mean);
        let _ = writeln!(
            s,
            "{:<18} {:>6}  {:>31}  {:>34}  {:>14}",
            t.test,
            t.points,
            cols(|st| st.nominal),
            cols(|st| st.calibrated),
            pct(mean.and_then(|st| st.improvement.flatten()))
        );
    }
}

/// The plan as text (`kincal plan` without `--json`).
pub fn plan(doc: &PlanDoc) -> String {
    let um = |mm: f64| mm * 1000.0;
    let mut s = format!(
        "plan for {} ({}, model {}, objective {}): {} poses from {} candidates (seed {})\n",
        doc.robot, doc.kind, doc.model, doc.objective, doc.points, doc.candidates, doc.seed
    );
    s += &format!(
        "noise {:.1} um ({}); criterion: {}\n",
        um(doc.noise_mm),
        if doc.kind == "3d" {
            "per axis"
        } else {
            "radial"
        },
        doc.criterion
    );
    s += &format!(
        "predicted validation error (RMS): planned {:.1} um, random poses {:.1} um (mean of {} random designs), ratio {:.2}\n",
        um(doc.predicted_rms_mm),
        um(doc.random_rms_mm),
        doc.random_designs,
        doc.predicted_rms_mm / doc.random_rms_mm
    );
    if let Some(t) = doc.target_mm {
        s += &format!(
            "target {:.1} um: {} with {} poses (at least {} are needed for the unknowns)\n",
            um(t),
            if doc.target_reached == Some(true) {
                "reached"
            } else {
                "NOT reached"
            },
            doc.points,
            doc.min_points
        );
    }
    if let Some(e) = &doc.encoder {
        s += &format!(
            "encoder at x {:.0} y {:.0} z {:.0} mm (base frame){}\n",
            e.x,
            e.y,
            e.z,
            if e.proposed { ", proposed" } else { ", given" }
        );
    }
    s += "predicted standard errors   planned      random\n";
    for p in &doc.params {
        s += &format!(
            "  {:<12} {:>12.5} {:>11.5} {}\n",
            p.name, p.planned, p.random, p.unit
        );
    }
    if !doc.curve.is_empty() {
        s += "predicted error against N (um)\n      N  planned   random\n";
        for c in &doc.curve {
            s += &format!(
                "  {:>5} {:>8.1} {:>8.1}\n",
                c.points,
                um(c.planned_mm),
                um(c.random_mm)
            );
        }
    }
    s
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
