//! Prediction from a robot file or a stored result: `kincal predict` and
//! `POST /api/jobs/{id}/predict` give the same answer (see `calib::predict` for the model).
//!
//! The model is the robot file as it is (which may itself be a calibrated robot file with
//! `nongeometric` terms), or a Stage 2 result's calibrated robot (`post::calibrated_geometry`).
//! Joint readings come as rows of degrees; a CSV of them has a header naming `q1..qn` (other
//! columns, e.g. the `x, y, z` of a data file, are ignored).

use super::post::calibrated_geometry;
use crate::calib::kinematics::Geometry;
use crate::calib::predict::{check_row, predict_one};
use crate::calib::robots::Robot;
use crate::calib::{Error, Stop};
use crate::dataset::{AngleUnit, Delimiter};
use crate::docs::{PredictionDoc, Stage2Doc};
use std::sync::atomic::{AtomicBool, Ordering};

/// Most rows one `POST /api/jobs/{id}/predict` may carry.
pub const MAX_PREDICT_ROWS: usize = 10_000;

fn invalid(m: impl Into<String>) -> Error {
    Error::Refused(m.into())
}

/// The model to predict with: `result`'s calibrated robot, else `robot` as it is.
pub fn model(result: Option<&Stage2Doc>, robot: &Robot) -> Result<Geometry, Error> {
    match result {
        Some(r) => calibrated_geometry(r, robot),
        None => Ok(robot.geometry()),
    }
}

/// The tool poses of `geo` at each row of `rows` (degrees): 1 to `max_rows` rows, each checked
/// (the error names the row, counted from 1, and the joint); stops with `Cancelled` once
/// `cancel` is set.
pub fn predict_with(
    geo: &Geometry,
    rows: &[Vec<f64>],
    orientation: bool,
    max_rows: usize,
    cancel: &AtomicBool,
) -> Result<PredictionDoc, Error> {
    if rows.is_empty() || rows.len() > max_rows {
        return Err(invalid(format!(
            "joints: give 1 to {max_rows} rows of joint readings, got {}",
            rows.len()
        )));
    }
    for (i, q) in rows.iter().enumerate() {
        check_row(i + 1, q, geo.joints).map_err(|e| invalid(format!("joints: {e}")))?;
    }
    let mut points = Vec::with_capacity(rows.len());
    for (i, q) in rows.iter().enumerate() {
        if i % 1024 == 0 && cancel.load(Ordering::Relaxed) {
            return Err(Error::Stopped(Stop::Cancelled));
        }
        points.push(predict_one(geo, q, orientation));
    }
    Ok(PredictionDoc { points })
}

/// The fields of each non-blank line of `text` with its line number.
fn split_lines(
    text: &str,
    delimiter: Option<Delimiter>,
) -> Result<Vec<(usize, Vec<String>)>, Error> {
    let text = text.trim_start_matches('\u{feff}');
    let Some(first) = text.lines().find(|l| !l.trim().is_empty()) else {
        return Err(invalid("joints: the file is empty"));
    };
    let delimiter = delimiter.unwrap_or_else(|| Delimiter::detect(first));
    let Some(byte) = delimiter.byte() else {
        return Ok(text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| (i + 1, l.split_whitespace().map(str::to_string).collect()))
            .collect());
    };
    let mut rdr = csv::ReaderBuilder::new()
        .delimiter(byte)
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(text.as_bytes());
    let mut out = Vec::new();
    for rec in rdr.records() {
        let rec = rec.map_err(|e| invalid(format!("joints: {e}")))?;
        let line = rec.position().map_or(0, |p| p.line() as usize);
        if rec.iter().all(str::is_empty) {
            continue;
        }
        out.push((line, rec.iter().map(str::to_string).collect()));
    }
    Ok(out)
}

/// Rows of joint readings (degrees) from a CSV whose header names `q1..q{joints}`, readings in
/// `unit`; errors name the line and column.
pub fn joints_from_csv(
    text: &str,
    joints: usize,
    unit: AngleUnit,
    delimiter: Option<Delimiter>,
) -> Result<Vec<Vec<f64>>, Error> {
    let lines = split_lines(text, delimiter)?;
    let (header_line, header) = &lines[0];
    let names: Vec<String> = header.iter().map(|h| h.to_ascii_lowercase()).collect();
    if names.first().is_some_and(|h| h.parse::<f64>().is_ok()) {
        return Err(invalid(format!(
            "joints line {header_line}: the file needs a header line naming q1..q{joints}"
        )));
    }
    let cols = (1..=joints)
        .map(|k| {
            let name = format!("q{k}");
            names.iter().position(|h| *h == name).ok_or_else(|| {
                invalid(format!(
                    "joints line {header_line}: no column {name}; the header needs q1..q{joints} for this robot"
                ))
            })
        })
        .collect::<Result<Vec<usize>, Error>>()?;
    let mut rows = Vec::with_capacity(lines.len() - 1);
    for (line, fields) in &lines[1..] {
        let mut q = Vec::with_capacity(joints);
        for (k, &c) in cols.iter().enumerate() {
            let s = fields.get(c).map_or("", String::as_str);
            let v = s
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    invalid(format!(
                        "joints line {line}, column {} (q{}): '{}' is not a number",
                        c + 1,
                        k + 1,
                        s.chars().take(40).collect::<String>().escape_debug()
                    ))
                })?;
            q.push(unit.to_deg(v));
        }
        check_row(rows.len() + 1, &q, joints)
            .map_err(|e| invalid(format!("joints line {line}: {e}")))?;
        rows.push(q);
    }
    if rows.is_empty() {
        return Err(invalid("joints: the file has a header but no rows"));
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::robots::find_preset;

    #[test]
    fn joint_files_are_read_by_header_in_any_delimiter_and_unit() {
        let a = joints_from_csv("x,q2,q1\n5,20,10\n\n6,-1,2.5\n", 2, AngleUnit::Deg, None).unwrap();
        assert_eq!(a, vec![vec![10.0, 20.0], vec![2.5, -1.0]]);
        let b = joints_from_csv("Q1 Q2\n3.14159 0\n", 2, AngleUnit::Rad, None).unwrap();
        assert!((b[0][0] - 180.0).abs() < 1e-3 && b[0][1] == 0.0);
        let c = joints_from_csv("q1;q2\n1;2\n", 2, AngleUnit::Deg, None).unwrap();
        assert_eq!(c, vec![vec![1.0, 2.0]]);
        let e = joints_from_csv("1,2\n3,4\n", 2, AngleUnit::Deg, None).unwrap_err();
        assert!(
            e.to_string().contains("line 1: the file needs a header"),
            "{e}"
        );
        let e = joints_from_csv("q1,q3\n1,2\n", 2, AngleUnit::Deg, None).unwrap_err();
        assert!(e.to_string().contains("no column q2"), "{e}");
        let e = joints_from_csv("q1,q2\n1,2\n1,abc\n", 2, AngleUnit::Deg, None).unwrap_err();
        assert!(
            e.to_string()
                .contains("joints line 3, column 2 (q2): 'abc'"),
            "{e}"
        );
        let e = joints_from_csv("q1,q2\n1,9000\n", 2, AngleUnit::Deg, None).unwrap_err();
        assert!(e.to_string().contains("line 2: row 1: q2"), "{e}");
        assert!(joints_from_csv("q1,q2\n", 2, AngleUnit::Deg, None).is_err());
        assert!(joints_from_csv("  \n", 2, AngleUnit::Deg, None).is_err());
    }

    #[test]
    fn rows_are_counted_and_checked() {
        let geo = find_preset("HP20D").unwrap().geometry();
        let no = AtomicBool::new(false);
        let row = vec![0.0; 6];
        let e = predict_with(&geo, &[], false, 3, &no).unwrap_err();
        assert!(e.to_string().contains("give 1 to 3 rows"), "{e}");
        let e = predict_with(&geo, &vec![row.clone(); 4], false, 3, &no).unwrap_err();
        assert!(e.to_string().contains("got 4"), "{e}");
        let e = predict_with(&geo, &[row.clone(), vec![0.0; 5]], false, 3, &no).unwrap_err();
        assert!(e.to_string().contains("joints: row 2 has 5"), "{e}");
        let doc = predict_with(&geo, std::slice::from_ref(&row), false, 3, &no).unwrap();
        assert_eq!(doc.points.len(), 1);
        let yes = AtomicBool::new(true);
        assert_eq!(
            predict_with(&geo, &[row], false, 3, &yes).unwrap_err(),
            Error::Stopped(Stop::Cancelled)
        );
    }
}
