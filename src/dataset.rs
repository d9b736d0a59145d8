//! Calibration CSV files: `q1..qn,x,y,z` (3D) or `q1..qn,r` (1D), degrees and millimetres, one row
//! per configuration, with optional `group` and `pose` columns for validation sets.
//! A UTF-8 BOM and CRLF line ends are accepted. Every error names the line and column.

use crate::calib::objective::Measurements;
use crate::calib::params::Method;
use std::fmt;

/// A parsed calibration or validation dataset, in the units of the file (degrees, mm).
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    pub kind: Method,
    pub joints: usize,
    /// Joint readings in degrees, row-major `points x joints`.
    pub q_deg: Vec<f64>,
    /// Measurements in mm, row-major `points x 3` (3D) or `points` (1D).
    pub values: Vec<f64>,
    /// Optional `group` column: rows sharing a commanded position (1D deviation metric).
    pub group: Option<Vec<String>>,
    /// Optional `pose` column: rows sharing a commanded pose (ISO 9283).
    pub pose: Option<Vec<String>>,
    /// The file line of each data row (the header is line 1), for messages about rows.
    pub lines: Vec<u64>,
}

impl Dataset {
    pub fn points(&self) -> usize {
        self.q_deg.len() / self.joints
    }

    pub fn q_row(&self, i: usize) -> &[f64] {
        &self.q_deg[i * self.joints..(i + 1) * self.joints]
    }

    /// The measurements in core units (radians).
    pub fn measurements(&self) -> Measurements {
        let q: Vec<f64> = self.q_deg.iter().map(|v| v.to_radians()).collect();
        match self.kind {
            Method::ThreeD => Measurements::three_d(self.joints, q, self.values.clone()),
            Method::OneD => Measurements::one_d(self.joints, q, self.values.clone()),
        }
    }
}

/// A refusal of a CSV file, with its place.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DatasetError {
    pub line: Option<u64>,
    pub column: Option<usize>,
    pub message: String,
}

impl fmt::Display for DatasetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (self.line, self.column) {
            (Some(l), Some(c)) => write!(f, "line {l}, column {c}: {}", self.message),
            (Some(l), None) => write!(f, "line {l}: {}", self.message),
            _ => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for DatasetError {}

fn err(line: Option<u64>, column: Option<usize>, message: impl Into<String>) -> DatasetError {
    DatasetError {
        line,
        column,
        message: message.into(),
    }
}

/// Fewest rows a dataset may have at all; the solver asks for more (twice the parameters).
pub const MIN_ROWS: usize = 3;

struct Layout {
    kind: Method,
    joints: usize,
    value_cols: Vec<usize>,
    group_col: Option<usize>,
    pose_col: Option<usize>,
}

fn layout(header: &[String]) -> Result<Layout, DatasetError> {
    let line = Some(1);
    let mut joints = 0;
    while joints < header.len() && header[joints] == format!("q{}", joints + 1) {
        joints += 1;
    }
    if joints == 0 {
        return Err(err(
            line,
            Some(1),
            format!(
                "header must start with q1,q2,...: found '{}'; expected q1,...,qn,x,y,z (3D) or q1,...,qn,r (1D)",
                header.first().map(String::as_str).unwrap_or("")
            ),
        ));
    }
    let find = |name: &str| header.iter().position(|h| h == name);
    let rest: Vec<&str> = header[joints..].iter().map(String::as_str).collect();
    let known = ["x", "y", "z", "r", "group", "pose"];
    if let Some((i, h)) = rest.iter().enumerate().find(|(_, h)| !known.contains(h)) {
        return Err(err(
            line,
            Some(joints + i + 1),
            format!(
                "unknown column '{h}' after q1..q{joints}; allowed are x,y,z (3D), r (1D), group, pose"
            ),
        ));
    }
    for name in known {
        if rest.iter().filter(|h| **h == name).count() > 1 {
            return Err(err(line, None, format!("column '{name}' appears twice")));
        }
    }
    let (kind, value_cols) = match (find("x"), find("y"), find("z"), find("r")) {
        (Some(x), Some(y), Some(z), None) => (Method::ThreeD, vec![x, y, z]),
        (None, None, None, Some(r)) => (Method::OneD, vec![r]),
        (_, _, _, Some(_)) => {
            return Err(err(
                line,
                None,
                "a file has either x,y,z (3D) or r (1D) columns, not both",
            ));
        }
        _ => {
            return Err(err(
                line,
                None,
                format!(
                    "after q1..q{joints} the header needs x,y,z (3D positions) or r (1D radial distances)"
                ),
            ));
        }
    };
    Ok(Layout {
        kind,
        joints,
        value_cols,
        group_col: find("group"),
        pose_col: find("pose"),
    })
}

fn number(field: &str, line: u64, col: usize, name: &str) -> Result<f64, DatasetError> {
    let t = field.trim();
    if t.is_empty() {
        return Err(err(Some(line), Some(col), format!("'{name}' is empty")));
    }
    let v: f64 = t.parse().map_err(|_| {
        err(
            Some(line),
            Some(col),
            format!("'{name}' value '{}' is not a number", truncate(t)),
        )
    })?;
    if !v.is_finite() {
        return Err(err(
            Some(line),
            Some(col),
            format!("'{name}' value '{}' is not finite", truncate(t)),
        ));
    }
    Ok(v)
}

fn truncate(s: &str) -> String {
    s.chars().take(40).collect()
}

/// Parses and checks a calibration CSV. `max_rows` bounds the number of data rows.
pub fn parse_csv(bytes: &[u8], max_rows: usize) -> Result<Dataset, DatasetError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    if std::str::from_utf8(bytes).is_err() {
        return Err(err(None, None, "the file is not UTF-8 text"));
    }
    let mut rdr = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .trim(csv::Trim::All)
        .from_reader(bytes);
    let mut records = rdr.records();
    let header: Vec<String> = match records.next() {
        None => return Err(err(None, None, "the file is empty: expected a header line")),
        Some(Err(e)) => return Err(csv_err(e)),
        Some(Ok(r)) => r.iter().map(|h| h.to_ascii_lowercase()).collect(),
    };
    let lay = layout(&header)?;
    let width = header.len();
    let mut data = Dataset {
        kind: lay.kind,
        joints: lay.joints,
        q_deg: Vec::new(),
        values: Vec::new(),
        group: lay.group_col.map(|_| Vec::new()),
        pose: lay.pose_col.map(|_| Vec::new()),
        lines: Vec::new(),
    };
    for rec in records {
        let rec = rec.map_err(csv_err)?;
        let line = rec.position().map(|p| p.line()).unwrap_or(0);
        if rec.len() == 1 && rec[0].is_empty() {
            continue;
        }
        if rec.len() != width {
            return Err(err(
                Some(line),
                None,
                format!(
                    "row has {} columns but the header has {width} ({})",
                    rec.len(),
                    header.join(",")
                ),
            ));
        }
        if data.points() >= max_rows {
            return Err(err(
                Some(line),
                None,
                format!("too many rows: at most {max_rows} configurations are accepted"),
            ));
        }
        for j in 0..lay.joints {
            data.q_deg.push(number(&rec[j], line, j + 1, &header[j])?);
        }
        for &c in &lay.value_cols {
            let v = number(&rec[c], line, c + 1, &header[c])?;
            if lay.kind == Method::OneD && v <= 0.0 {
                return Err(err(
                    Some(line),
                    Some(c + 1),
                    format!("radial distance 'r' must be positive, got {v}"),
                ));
            }
            data.values.push(v);
        }
        for (col, out) in [
            (lay.group_col, &mut data.group),
            (lay.pose_col, &mut data.pose),
        ] {
            if let (Some(c), Some(v)) = (col, out.as_mut()) {
                if rec[c].is_empty() {
                    return Err(err(
                        Some(line),
                        Some(c + 1),
                        format!("'{}' is empty", header[c]),
                    ));
                }
                v.push(rec[c].to_string());
            }
        }
        data.lines.push(line);
    }
    check_whole(&data)?;
    Ok(data)
}

fn csv_err(e: csv::Error) -> DatasetError {
    let line = e.position().map(|p| p.line());
    let message = match e.kind() {
        csv::ErrorKind::Utf8 { .. } => "the row is not valid UTF-8 text".to_string(),
        _ => format!("malformed CSV: {e}"),
    };
    err(line, None, message)
}

fn check_whole(data: &Dataset) -> Result<(), DatasetError> {
    let n = data.points();
    if n < MIN_ROWS {
        return Err(err(
            None,
            None,
            format!(
                "too few points: {n} data rows, at least {MIN_ROWS} are needed (and twice the number of parameters to calibrate)"
            ),
        ));
    }
    let max_q = data.q_deg.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if let Some(i) = data.q_deg.iter().position(|v| v.abs() > 720.0) {
        return Err(err(
            Some(i as u64 / data.joints as u64 + 2),
            Some(i % data.joints + 1),
            format!(
                "joint reading {} deg is beyond +-720 deg: joint values must be in degrees",
                data.q_deg[i]
            ),
        ));
    }
    if n >= 5 && max_q <= std::f64::consts::TAU + 1e-9 {
        return Err(err(
            None,
            None,
            format!(
                "every joint reading lies within +-{max_q:.3}: these look like radians, but kincal expects degrees"
            ),
        ));
    }
    let max_v = data.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if max_v < 5.0 {
        let cols = if data.kind == Method::ThreeD {
            "x,y,z"
        } else {
            "r"
        };
        return Err(err(
            None,
            None,
            format!(
                "every {cols} value is below 5 (largest {max_v}): these look like metres, but kincal expects millimetres"
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows3(n: usize) -> String {
        let mut s = String::from("q1,q2,q3,x,y,z\n");
        for i in 0..n {
            s += &format!("{},{},{},{},{},{}\n", i * 10, 20, -30, 100 + i, 200, 300);
        }
        s
    }

    #[test]
    fn reads_3d_with_bom_and_crlf() {
        let text = format!("\u{feff}{}", rows3(6).replace('\n', "\r\n"));
        let d = parse_csv(text.as_bytes(), 100).unwrap();
        assert_eq!((d.kind, d.joints, d.points()), (Method::ThreeD, 3, 6));
        assert_eq!(d.values[3], 101.0);
    }

    #[test]
    fn names_line_and_column_of_a_bad_number() {
        let text = rows3(6).replace("103,200", "103,abc");
        let e = parse_csv(text.as_bytes(), 100).unwrap_err();
        assert_eq!((e.line, e.column), (Some(5), Some(5)));
        assert!(e.to_string().contains("line 5, column 5"), "{e}");
    }

    #[test]
    fn refuses_nan_missing_columns_and_units() {
        let e = parse_csv(rows3(6).replace("102,200", "NaN,200").as_bytes(), 100).unwrap_err();
        assert_eq!(e.line, Some(4));
        let e = parse_csv(rows3(6).replace("102,200,300", "102,200").as_bytes(), 100).unwrap_err();
        assert!(e.message.contains("columns"), "{e}");
        let e = parse_csv(b"q1,q2,r\n1,2,0.5\n2,3,0.5\n3,4,0.6\n", 100).unwrap_err();
        assert!(
            e.message.contains("radians") || e.message.contains("metres"),
            "{e}"
        );
        let e = parse_csv(rows3(2).as_bytes(), 100).unwrap_err();
        assert!(e.message.contains("too few"), "{e}");
        let e = parse_csv(rows3(8).as_bytes(), 5).unwrap_err();
        assert!(e.message.contains("too many rows"), "{e}");
    }
}
