//! The report's first box: the answer before the tables. Before → after on held-out data (or
//! on the calibration data, with a warning, when none was given), the percentage better
//! (`(before - after) / before`, as the tables), the model and why it was chosen, and what is
//! left: the joint whose angle the remaining error follows most (`calib::metrics::trend`), with
//! one small plot of the error against each joint's angle.

use super::esc;
use super::svg::svg_scatter;
use crate::calib::metrics::trend::{JointTrend, NOTABLE_R2, joint_trends, ranked};
use crate::docs::Stage2Doc;
use std::fmt::Write;

/// The joint readings of the points the verdict reads: the held-out data's when the job was
/// validated, else the calibration data's (rows fitted, in order).
#[derive(Debug, Clone, PartialEq)]
pub struct PointJoints {
    pub joints: usize,
    /// Row-major `points x joints`, degrees.
    pub q_deg: Vec<f64>,
}

/// Which data the verdict's figures come from.
struct Figures<'a> {
    before: f64,
    after: f64,
    points: usize,
    held_out: bool,
    errors: &'a [f64],
}

impl Figures<'_> {
    /// `(before - after) / before` in percent, as the tables.
    fn better(&self) -> f64 {
        if self.before > 0.0 {
            100.0 * (self.before - self.after) / self.before
        } else {
            0.0
        }
    }

    fn word(&self) -> &'static str {
        if self.better() >= 0.0 {
            "better"
        } else {
            "worse"
        }
    }

    /// The joints strongest first, when `joints` are the readings of these errors' points.
    fn trends(&self, joints: Option<&PointJoints>) -> Option<Vec<JointTrend>> {
        let j = joints.filter(|j| j.q_deg.len() == j.joints * self.errors.len())?;
        Some(ranked(joint_trends(&j.q_deg, j.joints, self.errors)))
    }
}

fn figures(d: &Stage2Doc) -> Figures<'_> {
    match &d.validation {
        Some(v) => Figures {
            before: v.nominal_rms(),
            after: v.calibrated_rms(),
            points: v.points(),
            held_out: true,
            errors: v.calibrated_errors(),
        },
        None => Figures {
            before: d.rms_before_mm,
            after: d.rms_after_mm,
            points: d.points,
            held_out: false,
            errors: &d.point_residuals_after_mm,
        },
    }
}

/// The model line: auto's choice and its reason, or the set as asked.
fn model_line(d: &Stage2Doc, asked_model: Option<&str>) -> String {
    match &d.auto {
        Some(a) => format!("Model chosen by auto: {}.", esc(&a.reason)),
        None => format!(
            "Model: {} ({} parameters), as the job asked.",
            esc(asked_model.unwrap_or("the parameters given")),
            d.parameters.len()
        ),
    }
}

/// The "what is left" line, from the trends strongest first.
fn left_line(ranked: &[JointTrend], held_out: bool) -> String {
    let on = if held_out { "held-out" } else { "calibration" };
    match ranked.first() {
        Some(t) if t.r2 >= NOTABLE_R2 => {
            let mut s = format!(
                "What is left follows <strong>joint {}</strong> most: a first harmonic of q{} explains {:.0}% of the remaining error's variance on the {on} points",
                t.joint,
                t.joint,
                100.0 * t.r2
            );
            if let Some(n) = ranked.get(1).filter(|n| n.r2 >= NOTABLE_R2) {
                let _ = write!(s, ", then joint {} ({:.0}%)", n.joint, 100.0 * n.r2);
            }
            s + ". A geometric model cannot take that up (gravity, gear errors)."
        }
        Some(t) => format!(
            "What is left follows no joint: no joint's angle explains {:.0}% of the remaining error's variance (the most, joint {}, {:.0}%); it looks like measurement noise.",
            100.0 * NOTABLE_R2,
            t.joint,
            100.0 * t.r2
        ),
        None => String::new(),
    }
}

/// The verdict as plain lines (the CLI prints them before its tables): the same figures,
/// model and joint as the report's box.
pub fn text(d: &Stage2Doc, asked_model: Option<&str>, joints: Option<&PointJoints>) -> String {
    let f = figures(d);
    let on = if f.held_out {
        format!("{} held-out points", f.points)
    } else {
        format!(
            "the {} calibration points (no held-out data: validate on other poses)",
            f.points
        )
    };
    let strip = |h: String| {
        h.replace("<strong>", "")
            .replace("</strong>", "")
            .replace("&lt;", "<")
            .replace("&gt;", ">")
            .replace("&quot;", "\"")
            .replace("&amp;", "&")
    };
    let mut out = format!(
        "verdict: error {:.3} -> {:.3} mm RMS on {on}: {:.0}% {}\n",
        f.before,
        f.after,
        f.better(),
        f.word()
    );
    out += &format!("         {}\n", strip(model_line(d, asked_model)));
    if let Some(trends) = f.trends(joints) {
        out += &format!("         {}\n", strip(left_line(&trends, f.held_out)));
    }
    out
}

/// The verdict box of a Stage 2 report; `joints` are the readings of the points its figures
/// come from (none: no per-joint analysis).
pub fn verdict(d: &Stage2Doc, asked_model: Option<&str>, joints: Option<&PointJoints>) -> String {
    let f = figures(d);
    let on = if f.held_out {
        format!("on {} held-out points", f.points)
    } else {
        format!("on the {} calibration points", f.points)
    };
    let mut out =
        String::from("<section class=\"verdict\" aria-label=\"Verdict\"><h2>Verdict</h2>");
    let _ = write!(
        out,
        "<p class=\"headline\">Error {:.3} → <strong>{:.3} mm</strong> RMS {on}: <strong>{:.0}% {}</strong>.</p>",
        f.before,
        f.after,
        f.better(),
        f.word()
    );
    if !f.held_out {
        out.push_str("<p class=\"warn\">No held-out data was given: these figures are on the points the model was fitted to and flatter it. Validate on poses not used for the fit.</p>");
    }
    let _ = write!(out, "<p>{}</p>", model_line(d, asked_model));
    if let (Some(j), Some(trends)) = (joints, f.trends(joints)) {
        let _ = write!(
            out,
            "<p>{} One plot per joint below: the remaining error against the angle.</p>",
            left_line(&trends, f.held_out)
        );
        out.push_str(&joint_plots(j, f.errors, &trends));
    }
    out.push_str("</section>");
    out
}

/// One small plot per joint: the remaining error against the joint's angle.
fn joint_plots(j: &PointJoints, errors: &[f64], trends: &[JointTrend]) -> String {
    let mut out = String::from("<div class=\"joint-plots\">");
    for k in 0..j.joints {
        let xs: Vec<f64> = (0..errors.len())
            .map(|i| j.q_deg[i * j.joints + k])
            .collect();
        let r2 = trends
            .iter()
            .find(|t| t.joint == k + 1)
            .map_or(0.0, |t| t.r2);
        let title = format!("Error against q{} (R² {:.2})", k + 1, r2);
        out.push_str(&svg_scatter(
            &title,
            &xs,
            errors,
            &format!("q{} deg", k + 1),
        ));
    }
    out.push_str("</div>");
    out
}
