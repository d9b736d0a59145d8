//! The orientation figures of 6D data in the text and HTML reports: the fit's orientation
//! error and the held-out orientation validation (RMS and max, ISO 9283 `AP_a, AP_b, AP_c`),
//! in degrees.

use super::esc;
use crate::docs::validation::ValidationDoc;
use crate::docs::{OrientationFit, Stage2Doc};

fn deg(v: f64) -> String {
    format!("{v:.4}")
}

/// One line on the fit's orientation error, if the data had orientations.
pub fn fit_line(d: &Stage2Doc) -> Option<String> {
    let o: &OrientationFit = d.orientation_fit.as_ref()?;
    Some(format!(
        "orientation error ({} rows) RMS {} -> {} deg, max {} -> {} deg",
        o.rows,
        deg(o.rms_before_deg),
        deg(o.rms_after_deg),
        deg(o.max_before_deg),
        deg(o.max_after_deg)
    ))
}

/// The lines on the held-out orientations, if the validation data had them.
pub fn validation_lines(v: &ValidationDoc) -> Vec<String> {
    let ValidationDoc::ThreeD(d) = v else {
        return Vec::new();
    };
    let Some(o) = &d.orientation else {
        return Vec::new();
    };
    let mut out = vec![format!(
        "held-out orientation error ({} rows): RMS {} -> {} deg, max {} -> {} deg (nominal -> calibrated)",
        o.rows,
        deg(o.nominal.rms_deg),
        deg(o.calibrated.rms_deg),
        deg(o.nominal.max_deg),
        deg(o.calibrated.max_deg)
    )];
    if let (Some(n), Some(c)) = (&o.iso9283_nominal, &o.iso9283_calibrated) {
        let abc = |a: &[f64; 3]| a.map(deg).join(", ");
        out.push(format!(
            "ISO 9283 orientation accuracy over {} repeated poses: max |AP_a, AP_b, AP_c| {} -> {} deg",
            c.poses.len(),
            abc(&n.ap_abc_max_deg),
            abc(&c.ap_abc_max_deg)
        ));
    }
    out
}

/// The same as HTML paragraphs.
pub fn html(lines: &[String]) -> String {
    lines
        .iter()
        .map(|l| format!("<p>{}.</p>", esc(l)))
        .collect()
}
