//! A printable HTML report of one job: robot, data, model, chapter 4's tables, SVG plots and the
//! validation. Inline SVG, no scripts, no inline style: the look comes from [`REPORT_CSS`], which
//! the server serves at `/api/report.css` and the page links relatively.

use super::esc;
use super::svg::{svg_bars, svg_lines};
use crate::docs::table::{self as docs_table, Cell, Flag, Stat, StatKind, Table};
use crate::docs::{
    AutoDoc, CalibratedRobot, ResultDoc, Stage1Doc, Stage2Doc, TestStatsDoc, ValidationDoc,
};
use std::fmt::Write;

fn num(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "—".into()
    }
}

fn num_opt(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(|| "—".into(), |v| num(v, digits))
}

/// Text, escaped; `—` for none.
fn text(v: Option<&str>) -> String {
    v.map_or_else(|| "—".into(), esc)
}

/// A list of names as JSON (`["a1","a2"]`), escaped.
fn list<T: serde::Serialize>(v: &T) -> String {
    esc(&serde_json::to_string(v).unwrap_or_default())
}

/// The header's parameters: the request's list, else those the result estimated (named as
/// chosen by model auto when it chose them), else a dash.
fn parameter_names(asked: Option<&Vec<String>>, s2: Option<&Stage2Doc>) -> String {
    if let Some(p) = asked {
        return list(p);
    }
    match s2 {
        Some(d) if !d.parameters.is_empty() => {
            let names: Vec<&str> = d.parameters.iter().map(|e| e.name.as_str()).collect();
            let how = if d.auto.is_some() {
                "chosen by auto"
            } else {
                "of the model"
            };
            format!("{} ({}, {how})", esc(&names.join(", ")), names.len())
        }
        _ => "—".into(),
    }
}

/// The report's stylesheet (served at `/api/report.css`).
pub const REPORT_CSS: &str = "body{font:14px/1.45 system-ui,sans-serif;max-width:900px;margin:2em auto;padding:0 1em;color:#222}\
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}\
td:first-child,th:first-child{text-align:left}tr.flagged{background:#fde2e0}figure{margin:1em 0}\
svg{width:100%;max-width:560px;height:auto;border:1px solid #eee}.note{color:#666;font-size:12px}\
@page{margin:12mm}@media print{body{margin:0;max-width:none;padding:0}figure,table,tr,svg,.verdict{break-inside:avoid}h2,h3{break-after:avoid}thead{display:table-header-group}}\n.verdict{border:2px solid #2e86c1;border-radius:6px;padding:.4em 1em;margin:1em 0;break-inside:avoid}.verdict h2{margin-top:.3em}.verdict .headline{font-size:1.15em}.verdict .warn{color:#a04000}.joint-plots{display:flex;flex-wrap:wrap;gap:.5em}.joint-plots figure.small{margin:0;flex:0 0 calc(33.3% - .5em)}.joint-plots figure.small svg{width:100%}figure,table{break-inside:avoid}";

/// What the report says about the job itself, besides its result.
#[derive(Debug, Clone, Default)]
pub struct ReportJob {
    pub id: String,
    pub status: String,
    pub created_at: Option<String>,
    pub finished_at: Option<String>,
    pub error: Option<String>,
    /// The request's `model` and `params`, as the client gave them.
    pub model: Option<String>,
    pub params: Option<Vec<String>>,
    /// `None` until the job has succeeded.
    pub result: Option<ResultDoc>,
    /// The joint readings of the points the verdict reads (see `verdict::PointJoints`).
    pub joints: Option<super::verdict::PointJoints>,
}

/// A cell of the report: a number with its decimals, `—` where there is none.
fn cell(c: &Cell) -> String {
    match c {
        Cell::Text(t) => esc(t),
        Cell::Param { name, unit } => format!("{} in {}", esc(name), esc(unit)),
        Cell::Count(n) => n.to_string(),
        Cell::Num(v, digits) => num_opt(*v, *digits),
        Cell::Blank => String::new(),
    }
}

/// A table of `docs::table`: a flagged row is marked by its class, the chosen candidate in its
/// first cell.
fn table(t: &Table, out: &mut String) {
    out.push_str("<table");
    if let Some(name) = t.name {
        let _ = write!(out, " id=\"{name}\"");
    }
    out.push_str("><tr>");
    for h in t.header {
        let _ = write!(out, "<th>{h}</th>");
    }
    out.push_str("</tr>");
    for r in &t.rows {
        out.push_str(match r.flag {
            Some(Flag::Flagged) => "<tr class=\"flagged\">",
            _ => "<tr>",
        });
        for (k, c) in r.cells.iter().enumerate() {
            let chosen = k == 0 && r.flag == Some(Flag::Chosen);
            let _ = write!(
                out,
                "<td>{}{}</td>",
                cell(c),
                if chosen { " (chosen)" } else { "" }
            );
        }
        out.push_str("</tr>");
    }
    out.push_str("</table>");
}

/// What `model: auto` tried: each candidate's cross-validated RMS, the choice and why.
fn auto_section(a: &AutoDoc, out: &mut String) {
    let _ = write!(out, "<h3>Model auto</h3><p>{}</p>", esc(&a.reason));
    table(&docs_table::candidates(a), out);
    for w in &a.widened_bounds {
        let _ = write!(
            out,
            "<p>Widened the bound of {}: ±{} → ±{} {}.</p>",
            esc(&w.name),
            num(w.from, 3),
            num(w.to, 3),
            esc(&w.unit)
        );
    }
    if let Some(b) = &a.below_points_rule {
        let _ = write!(
            out,
            "<p>{} poses for {} unknowns: {} short of the twice-the-unknowns rule (§4.3), accepted by cross-validation.</p>",
            b.poses, b.unknowns, b.short_by
        );
    }
}

/// The strongly correlated pairs, in words.
fn correlated_note(pairs: &[crate::docs::Correlated], out: &mut String) {
    if pairs.is_empty() {
        return;
    }
    let list: Vec<String> = pairs
        .iter()
        .map(|c| format!("{} and {} ({:+.2})", esc(&c.a), esc(&c.b), c.rho))
        .collect();
    let _ = write!(
        out,
        "<p class=\"note\">Strongly correlated estimates (|ρ| ≥ 0.9): {}. The data determine each pair's combination well and each alone poorly; a pose-dependent term and the offset or twist of its joint, over a narrow joint range, are the usual pair.</p>",
        list.join(", ")
    );
}

fn stage2_section(r: &Stage2Doc, out: &mut String) {
    out.push_str("<h2>Stage 2: identified parameters</h2>");
    table(&docs_table::estimates(r), out);
    correlated_note(&r.correlated, out);
    if let Some(a) = &r.auto {
        auto_section(a, out);
    }
    let _ = write!(
        out,
        "<p>Residual RMS {} → {} mm, largest {} → {} mm. {} iterations, {} evaluations, termination: {}.</p>",
        num(r.rms_before_mm, 4),
        num(r.rms_after_mm, 4),
        num(r.max_before_mm, 4),
        num(r.max_after_mm, 4),
        r.iterations,
        r.evaluations,
        esc(&r.termination)
    );
    let fit: Vec<String> = super::orientation::fit_line(r).into_iter().collect();
    out.push_str(&super::orientation::html(&fit));
    if let Some(e) = &r.encoder {
        let _ = write!(
            out,
            "<p>Encoder at ({}, {}, {}) mm.</p>",
            num(e.x, 3),
            num(e.y, 3),
            num(e.z, 3)
        );
    }
    out.push_str(&svg_lines(
        "Cost per iteration (mm², log scale)",
        &[("cost", "#2e86c1", r.cost_history.clone())],
        true,
    ));
    out.push_str(&svg_lines(
        "Residual of each point (mm, log scale)",
        &[
            ("before", "#c0392b", r.point_residuals_before_mm.clone()),
            ("after", "#27ae60", r.point_residuals_after_mm.clone()),
        ],
        true,
    ));
    outlier_section(r, out);
    if let Some(spec) = &r.calibrated_robot {
        robot_section(spec, out);
    }
    if let Some(v) = &r.validation {
        validation_section(v, out);
    }
}

/// The outlier screen's suspects, and what dropping them changed.
fn outlier_section(r: &Stage2Doc, out: &mut String) {
    let Some(scr) = &r.outlier_screen else {
        return;
    };
    let _ = write!(
        out,
        "<h2>Outliers</h2><p>{}. Threshold {} mm.</p>",
        esc(&scr.rule),
        num_opt(scr.threshold_mm, 4)
    );
    if r.outliers.is_empty() {
        out.push_str("<p>No row is suspect.</p>");
        return;
    }
    table(&docs_table::outliers(r), out);
    if let Some(first) = &scr.first_fit {
        let _ = write!(
            out,
            "<p>Dropped lines {}: residual RMS {} mm on {} points before, {} mm on {} after; validation RMS {} → {} mm.</p>",
            list(&r.dropped_lines),
            num(first.rms_after_mm, 4),
            first.points,
            num(r.rms_after_mm, 4),
            r.points,
            num_opt(first.validation_rms_mm, 4),
            num_opt(r.validation.as_ref().map(|v| v.calibrated_rms()), 4)
        );
        table(&docs_table::changes(first), out);
    }
}

/// The calibrated DH table, as a controller would take it.
fn robot_section(robot: &CalibratedRobot, out: &mut String) {
    out.push_str("<h2>Calibrated DH table</h2>");
    table(&docs_table::dh(robot), out);
    let CalibratedRobot(spec) = robot;
    let t = &spec.tool;
    let _ = write!(
        out,
        "<p>Tool x {} y {} z {} mm, rx {} ry {} rz {} deg.</p>",
        num(t.x, 3),
        num(t.y, 3),
        num(t.z, 3),
        num(t.rx, 3),
        num(t.ry, 3),
        num(t.rz, 3)
    );
    for (k, t) in spec.targets.iter().enumerate() {
        let _ = write!(
            out,
            "<p>Target {} (tool{}_x, tool{}_y, tool{}_z): x {} y {} z {} mm.</p>",
            k + 2,
            k + 2,
            k + 2,
            k + 2,
            num(t.x, 3),
            num(t.y, 3),
            num(t.z, 3)
        );
    }
}

/// The report's name of a validation statistic; `None` for those only the CLI's summary shows.
fn stat_label(kind: StatKind) -> Option<&'static str> {
    Some(match kind {
        StatKind::AxisRms(k) => [
            "ΔX RMS (alignment)",
            "ΔY RMS (alignment)",
            "ΔZ RMS (alignment)",
        ][k],
        StatKind::Mean => "Mean error",
        StatKind::Min => "Minimum error",
        StatKind::Max => "Maximum error",
        StatKind::Spread => "Spread",
        StatKind::StdDev => "Standard deviation",
        StatKind::Deviation => "Deviation",
        StatKind::RadialRms => "Radial RMS",
        StatKind::MaxAbs => "Largest radial residual",
        StatKind::Rms | StatKind::MeanAbs => return None,
    })
}

/// A statistic's row: both models with `digits` decimals and the improvement as given.
fn stat_row(label: &str, st: &Stat, digits: usize, improvement: &str, out: &mut String) {
    let _ = write!(
        out,
        "<tr><td>{label} mm</td><td>{}</td><td>{}</td><td>{improvement}</td></tr>",
        num_opt(st.nominal, digits),
        num_opt(st.calibrated, digits),
    );
}

/// A table of statistics, opened with its headings (`first` names the rows).
fn stat_table(first: &str, out: &mut String) {
    let _ = write!(
        out,
        "<table><tr><th>{first}</th><th>Nominal</th><th>Calibrated</th><th>Improvement</th></tr>"
    );
}

fn validation_section(v: &ValidationDoc, out: &mut String) {
    let _ = write!(out, "<h2>Validation on {} held-out points</h2>", v.points());
    stat_table("Statistic", out);
    for st in docs_table::validation(v) {
        if let Some(label) = stat_label(st.kind) {
            // An undefined improvement is "— %"; a statistic without one leaves it blank.
            let imp = st
                .improvement
                .map(|p| format!("{} %", num_opt(p, 2)))
                .unwrap_or_default();
            stat_row(label, &st, 4, &imp, out);
        }
    }
    let formula = match v {
        ValidationDoc::ThreeD(v) => &v.improvement.formula,
        ValidationDoc::OneD(v) => &v.improvement.formula,
    };
    let _ = write!(out, "</table><p class=\"note\">{}</p>", esc(formula));
    out.push_str(&super::orientation::html(
        &super::orientation::validation_lines(v),
    ));
    per_test_section(v.per_test(), out);
}

/// Table 4.3's "Performance Analysis": one block of rows per validation test.
fn per_test_section(tests: &[TestStatsDoc], out: &mut String) {
    if tests.is_empty() {
        return;
    }
    out.push_str("<h3>Validation per test</h3>");
    stat_table("Test", out);
    for t in tests {
        let _ = write!(
            out,
            "<tr><th colspan=\"4\">{} ({} points)</th></tr>",
            esc(&t.test),
            t.points
        );
        for st in docs_table::test_stats(t) {
            let label = stat_label(st.kind).unwrap_or_default();
            let imp = st
                .improvement
                .flatten()
                .map(|x| format!("{} %", num(x, 2)))
                .unwrap_or_default();
            stat_row(label, &st, 3, &imp, out);
        }
    }
    out.push_str("</table>");
}

fn stage1_section(r: &Stage1Doc, out: &mut String) {
    out.push_str("<h2>Stage 1: relevance assessment</h2>");
    table(&docs_table::spreads(r), out);
    let bars: Vec<(String, f64, bool)> = r
        .parameters
        .iter()
        .map(|p| (p.name.clone(), p.variance, p.flagged))
        .collect();
    let id = &r.identifiability;
    let _ = write!(
        out,
        "<p>Flagged (variance above {}): {}. Jacobian rank {}, condition number {}; unidentifiable: {}; dependent groups: {}; recommended: {}.</p>",
        num(r.threshold, 3),
        list(&r.flagged),
        id.rank,
        num(id.condition_number, 1),
        list(&id.unidentifiable),
        list(&id.dependent_groups),
        list(&id.recommended)
    );
    correlated_note(&id.correlated, out);
    out.push_str(&svg_bars(
        "Variance of each parameter across the starts",
        &bars,
    ));
}

/// The report page of a job.
pub fn job_report(job: &ReportJob) -> String {
    let r = job.result.as_ref();
    let mut out = String::from(
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><meta name=\"viewport\" content=\"width=device-width\">",
    );
    let _ = write!(out, "<title>kincal report {}</title>", esc(&job.id));
    // No inline style: the page is served under a CSP without 'unsafe-inline'. Saved on its own
    // it stays readable (plain tables; the plots keep their size and colours as attributes).
    out.push_str("<link rel=\"stylesheet\" href=\"../../report.css\"></head><body><main>");
    let _ = write!(
        out,
        "<h1>Calibration report: {}</h1>",
        text(r.map(|r| r.robot()))
    );
    let _ = write!(
        out,
        "<p>Job {} — status {} — created {} — finished {}.</p>",
        esc(&job.id),
        esc(&job.status),
        text(job.created_at.as_deref()),
        text(job.finished_at.as_deref())
    );
    let s2 = r.and_then(ResultDoc::stage2);
    let (method, points) = match r {
        Some(ResultDoc::Identify(d)) => (Some(d.method.as_str()), Some(d.points.to_string())),
        Some(ResultDoc::Assess(d)) => (Some(d.method.as_str()), None),
        None => (None, None),
    };
    let _ = write!(
        out,
        "<p>Method {} on {} points; model {}; parameters {}; solver {}; bounds {}.</p>",
        text(method),
        text(points.as_deref()),
        text(job.model.as_deref()),
        parameter_names(job.params.as_ref(), s2),
        text(s2.map(|d| d.solver.as_str())),
        text(s2.map(|d| d.bounds.as_str()))
    );
    match r {
        Some(ResultDoc::Assess(d)) => stage1_section(d, &mut out),
        Some(ResultDoc::Identify(d)) => {
            let model = d.model.as_deref().or(job.model.as_deref());
            out.push_str(&super::verdict::verdict(d, model, job.joints.as_ref()));
            stage2_section(d, &mut out)
        }
        None => {
            let _ = write!(out, "<p>No result yet. {}</p>", text(job.error.as_deref()));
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
    use crate::docs::{
        AutoCandidate, AutoDoc, BelowPointsRule, Estimate, EstimateChange, FirstFit, OutlierRow,
        OutlierScreen, WidenedBound,
    };

    fn fixture(name: &str) -> ResultDoc {
        let path = format!(
            "{}/tests/fixtures/results/{name}.json",
            env!("CARGO_MANIFEST_DIR")
        );
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
    }

    fn stage2() -> Stage2Doc {
        match fixture("stage2_3d") {
            ResultDoc::Identify(d) => *d,
            ResultDoc::Assess(_) => panic!("a Stage 2 fixture"),
        }
    }

    fn job(id: &str, result: ResultDoc) -> ReportJob {
        ReportJob {
            id: id.into(),
            status: "succeeded".into(),
            model: Some("dh-".into()),
            result: Some(result),
            ..ReportJob::default()
        }
    }

    #[test]
    fn the_report_lists_auto_candidates_and_the_choice() {
        let mut d = stage2();
        d.auto = Some(AutoDoc {
            chosen: "dh-".into(),
            parameters: vec![],
            reason: "dh- <is> the smallest".into(),
            folds: 5,
            poses: 24,
            cv_rms_mm: 0.1126,
            rule: String::new(),
            candidates: vec![
                AutoCandidate {
                    name: "dh-".into(),
                    parameters: vec![],
                    unknowns: 10,
                    cv_rms_mm: Some(0.1126),
                    fold_rms_mm: vec![],
                    note: None,
                },
                AutoCandidate {
                    name: "pivot-3".into(),
                    parameters: vec![],
                    unknowns: 3,
                    cv_rms_mm: None,
                    fold_rms_mm: vec![],
                    note: Some("fold 2: rank".into()),
                },
            ],
            widened_bounds: vec![WidenedBound {
                name: "a2".into(),
                unit: "mm".into(),
                from: 0.4,
                to: 0.8,
            }],
            below_points_rule: Some(BelowPointsRule {
                unknowns: 19,
                poses: 24,
                poses_the_rule_needs: 38,
                short_by: 14,
                note: String::new(),
            }),
        });
        let html = job_report(&job("2", ResultDoc::Identify(Box::new(d))));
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
        let mut d = stage2();
        d.parameters = vec![Estimate {
            name: "a1".into(),
            unit: "mm".into(),
            nominal: 150.0,
            estimate: 149.9,
            delta: -0.1,
            std_error: 0.01,
            at_bound: false,
        }];
        d.cost_history = vec![10.0, 0.1, 0.001];
        let html = job_report(&job("j<1>", ResultDoc::Identify(Box::new(d))));
        assert!(html.contains("j&lt;1&gt;"));
        assert_eq!(html.matches("<svg").count(), 2);
        assert!(html.contains("149.900"));
    }

    #[test]
    fn the_report_has_no_inline_style_or_script_and_links_its_stylesheet() {
        let mut doc = fixture("stage1");
        if let ResultDoc::Assess(d) = &mut doc {
            d.parameters[0].flagged = true;
        }
        let html = job_report(&job("3", doc));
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
        let d = stage2();
        let mut v = d.validation.clone().unwrap();
        if let ValidationDoc::ThreeD(v) = &mut v {
            v.per_test[0].test = "<step>".into();
            v.per_test[0].nominal.mean = 0.237;
            v.per_test[0].calibrated.mean = 0.043;
            v.per_test[0].improvement.mean = Some(81.86);
        }
        let mut out = String::new();
        validation_section(&v, &mut out);
        assert!(out.contains("&lt;step&gt; (8 points)"), "{out}");
        assert!(
            out.contains("<td>Mean error mm</td><td>0.237</td><td>0.043</td><td>81.86 %</td>"),
            "{out}"
        );
    }

    #[test]
    fn the_report_lists_the_outliers_and_the_refit() {
        let mut d = stage2();
        d.rms_after_mm = 0.08;
        d.points = 559;
        d.outliers = vec![OutlierRow {
            line: 74,
            row: 72,
            residual_mm: 2.5,
            whole_pose: false,
            target: None,
        }];
        d.dropped_lines = vec![74];
        let first = FirstFit {
            points: 564,
            rms_before_mm: 1.0,
            rms_after_mm: 0.19,
            max_after_mm: 1.0,
            sigma_mm: f64::NAN,
            parameters: vec![],
            changes: vec![EstimateChange {
                name: "a2".into(),
                unit: "mm".into(),
                first_fit: 1.0,
                refit: 1.1,
                change: 0.1,
                change_in_std_errors: Some(2.0),
            }],
            validation_rms_mm: None,
        };
        d.outlier_screen = Some(OutlierScreen {
            rule: "median + 6 robust sigmas".into(),
            threshold_mm: Some(0.43),
            first_fit: Some(first),
            ..crate::job::screen::screen_doc(None)
        });
        let html = job_report(&job("1", ResultDoc::Identify(Box::new(d))));
        assert!(
            html.contains("<table id=\"outliers\"><tr><th>Line</th>"),
            "{html}"
        );
        assert!(html.contains("<td>74</td><td>2.5000</td>"));
        assert!(html.contains("Dropped lines [74]: residual RMS 0.1900 mm on 564 points before, 0.0800 mm on 559 after"));
        assert!(html.contains("<td>a2 in mm</td><td>1.0000</td><td>1.1000</td>"));
    }

    #[test]
    fn the_report_opens_with_a_verdict_that_names_the_joint_the_error_follows() {
        let d = stage2();
        let v = d.validation.as_ref().expect("the fixture is validated");
        let n = v.points();
        // Joint 3's angle made up so that the held-out errors follow its cosine exactly.
        let errs = v.calibrated_errors().to_vec();
        let (lo, hi) = errs
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), e| (a.min(*e), b.max(*e)));
        let mut q = vec![0.0; n * 6];
        for (i, e) in errs.iter().enumerate() {
            let c = if hi > lo {
                2.0 * (e - lo) / (hi - lo) - 1.0
            } else {
                0.0
            };
            q[i * 6 + 2] = c.clamp(-1.0, 1.0).acos().to_degrees();
            q[i * 6] = 10.0 * i as f64;
            q[i * 6 + 4] = 37.0 * ((i * 7) % 5) as f64;
        }
        let mut j = job("5", ResultDoc::Identify(Box::new(d.clone())));
        j.joints = Some(super::super::verdict::PointJoints {
            joints: 6,
            q_deg: q,
        });
        let html = job_report(&j);
        let verdict = html.split("<h2>Stage 2").next().unwrap();
        assert!(verdict.contains("<h2>Verdict</h2>"), "{html}");
        let want = format!(
            "Error {:.3} → <strong>{:.3} mm</strong> RMS on {n} held-out points",
            v.nominal_rms(),
            v.calibrated_rms()
        );
        assert!(verdict.contains(&want), "{verdict}");
        assert!(verdict.contains("% better"), "{verdict}");
        assert!(
            verdict.contains("follows <strong>joint 3</strong>"),
            "{verdict}"
        );
        assert_eq!(
            verdict.matches("<figure class=\"small\">").count(),
            6,
            "one plot per joint"
        );
        // Without held-out data the figures are the fit's, with a warning.
        let mut fit_only = d;
        fit_only.validation = None;
        let html = job_report(&job("6", ResultDoc::Identify(Box::new(fit_only))));
        assert!(
            html.contains("calibration points") && html.contains("No held-out data"),
            "{html}"
        );
    }

    #[test]
    fn a_job_without_a_result_says_why() {
        let html = job_report(&ReportJob {
            id: "4".into(),
            status: "failed".into(),
            error: Some("time <limit>".into()),
            ..ReportJob::default()
        });
        assert!(
            html.contains("<p>No result yet. time &lt;limit&gt;</p>"),
            "{html}"
        );
    }
}
