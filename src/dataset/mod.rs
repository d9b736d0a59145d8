//! Calibration files: one row per configuration, joint readings `q1..qn` and either positions
//! `x,y,z` (3D) or radial distances `r` (1D), with optional `group`, `pose`, `test` and `target`
//! labels (`target`: which reflector of several on the tool a 3D row measured).
//!
//! kincal's own format has a header and commas, in degrees and millimetres. Other layouts are
//! read with `ParseOptions`: a length unit (mm, m, in) and an angle unit (deg, rad) converted
//! while parsing, a delimiter (comma, semicolon, tab, whitespace; detected from the first
//! non-blank line unless given), and column names for a file without a header (`-` skips a
//! column). `parse_paired` reads a file of joints beside a file of positions, row by row.
//! A UTF-8 BOM and CRLF line ends are accepted. Every error names the file, line and column.

pub mod cache;
mod checks;
mod options;
mod orientation;
mod paired;
mod rows;
pub mod text;

pub use options::{
    AngleUnit, ConvertedFrom, Delimiter, LABEL_COLUMNS, LengthUnit, OptionError, ParseOptions,
    SKIP, VALUE_COLUMNS, parse_columns,
};
pub use orientation::{EulerError, EulerOrder, ORIENTATION_COLUMNS, QUAT_TOLERANCE, rotation_of};
pub use paired::{parse_paired, parse_paired_targets};

use crate::calib::objective::Measurements;
use crate::calib::params::Method;
use crate::calib::robots::MAX_LENGTH_MM;
use rows::{Row, char_name, check_width, foreign_char, read_rows};
use std::fmt;

/// A parsed calibration or validation dataset, in degrees and mm whatever the file's units.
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
    /// Optional `test` column: validation rows of one test (step, cube, roll of Table 4.3).
    pub test: Option<Vec<String>>,
    /// Optional `target` column: which of several reflectors on the tool the row measured.
    /// Targets are numbered in order of first appearance: the first is the tool point
    /// (`tool_x..`), the k-th has the offset `tool{k}_x, tool{k}_y, tool{k}_z`.
    pub target: Option<Vec<String>>,
    /// Optional orientation columns (6D): each row's measured tool frame as a unit quaternion
    /// `[w, x, y, z]`, `None` for a row that measured the position only (`orientation`).
    pub orientation: Option<Vec<Option<[f64; 4]>>>,
    /// The line each row came from (in the joints file of a pair).
    pub lines: Vec<u64>,
}

impl Dataset {
    pub fn points(&self) -> usize {
        self.q_deg.len() / self.joints
    }

    pub fn q_row(&self, i: usize) -> &[f64] {
        &self.q_deg[i * self.joints..(i + 1) * self.joints]
    }

    /// The measurements in core units (radians), each row on its target (`target_ids`).
    pub fn measurements(&self) -> Measurements {
        let q: Vec<f64> = self.q_deg.iter().map(|v| v.to_radians()).collect();
        let m = match self.kind {
            Method::ThreeD => Measurements::three_d(self.joints, q, self.values.clone()),
            Method::OneD => Measurements::one_d(self.joints, q, self.values.clone()),
        };
        let rot = self.orientation.iter().flatten();
        m.with_targets(self.target_ids(&self.target_labels()).unwrap_or_default())
            .with_rotations(rot.map(|o| o.as_ref().map(rotation_of)).collect())
    }

    /// The target labels in order of first appearance (`["1"]` without a `target` column).
    pub fn target_labels(&self) -> Vec<String> {
        let Some(t) = &self.target else {
            return vec!["1".to_string()];
        };
        let mut out: Vec<String> = Vec::new();
        for l in t {
            if !out.contains(l) {
                out.push(l.clone());
            }
        }
        out
    }

    /// Each row's target as an index into `labels` (the calibration data's targets, for a
    /// validation file); the error names the first row whose label is not among them.
    pub fn target_ids(&self, labels: &[String]) -> Result<Vec<usize>, DatasetError> {
        let Some(t) = &self.target else {
            return Ok(vec![0; self.points()]);
        };
        t.iter()
            .enumerate()
            .map(|(i, l)| {
                labels.iter().position(|x| x == l).ok_or_else(|| {
                    err(
                        self.lines.get(i).copied(),
                        None,
                        format!(
                            "target '{}' is not one of the calibration data's targets ({})",
                            truncate(l),
                            labels.join(", ")
                        ),
                    )
                })
            })
            .collect()
    }

    /// The pose of each row: rows with identical joint readings (to 1e-9 degrees) are repeated
    /// readings of one pose (the core's rule, `calib::objective::pose_ids`). Poses are numbered 0.. in order of first appearance.
    pub fn pose_ids(&self) -> Vec<usize> {
        crate::calib::objective::pose_ids(self.joints, &self.q_deg)
    }

    /// Pose labels for ISO 9283: the `pose` column if there is one, else the repeated readings
    /// of `pose_ids`, each named by the line of its first row (`line 2`).
    pub fn pose_labels(&self) -> Vec<String> {
        if let Some(p) = &self.pose {
            return p.clone();
        }
        let ids = self.pose_ids();
        let mut first = Vec::new();
        for (i, &id) in ids.iter().enumerate() {
            if id == first.len() {
                first.push(self.lines.get(i).copied().unwrap_or(i as u64 + 1));
            }
        }
        ids.iter()
            .map(|&id| format!("line {}", first[id]))
            .collect()
    }

    /// The dataset in kincal's own format (header, commas, degrees, mm); numbers are written
    /// as the shortest text that reads back to the same value, and a label a spreadsheet would
    /// run as a formula gets a leading `'` ([`text::spreadsheet_safe`]).
    pub fn to_csv(&self) -> String {
        let mut head: Vec<String> = (1..=self.joints).map(|i| format!("q{i}")).collect();
        let vals: &[&str] = if self.kind == Method::ThreeD {
            &["x", "y", "z"]
        } else {
            &["r"]
        };
        head.extend(vals.iter().map(|s| s.to_string()));
        let ori = self.orientation.as_ref();
        head.extend(
            ori.iter()
                .flat_map(|_| ORIENTATION_COLUMNS[3..].iter().map(|s| s.to_string())),
        );
        let labels: Vec<(&str, &Vec<String>)> = [
            ("group", &self.group),
            ("pose", &self.pose),
            ("test", &self.test),
            ("target", &self.target),
        ]
        .into_iter()
        .filter_map(|(n, v)| v.as_ref().map(|v| (n, v)))
        .collect();
        head.extend(labels.iter().map(|(n, _)| n.to_string()));
        let mut w = csv::Writer::from_writer(Vec::new());
        let _ = w.write_record(&head);
        for i in 0..self.points() {
            let mut rec: Vec<String> = self.q_row(i).iter().map(|v| v.to_string()).collect();
            let k = vals.len();
            rec.extend(
                self.values[i * k..(i + 1) * k]
                    .iter()
                    .map(|v| v.to_string()),
            );
            rec.extend(ori.iter().flat_map(|o| orientation::csv_cells(&o[i])));
            rec.extend(
                labels
                    .iter()
                    .map(|(_, v)| text::spreadsheet_safe(&v[i]).into_owned()),
            );
            let _ = w.write_record(&rec);
        }
        String::from_utf8(w.into_inner().unwrap_or_default()).unwrap_or_default()
    }
}

/// A refusal of a file, with its place.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DatasetError {
    /// Which file, when there are two (a pair of joints and positions).
    pub file: Option<String>,
    pub line: Option<u64>,
    pub column: Option<usize>,
    pub message: String,
}

impl fmt::Display for DatasetError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(file) = &self.file {
            write!(f, "{file}: ")?;
        }
        match (self.line, self.column) {
            (Some(l), Some(c)) => write!(f, "line {l}, column {c}: {}", self.message),
            (Some(l), None) => write!(f, "line {l}: {}", self.message),
            _ => f.write_str(&self.message),
        }
    }
}

impl std::error::Error for DatasetError {}

fn err(line: Option<u64>, column: Option<usize>, message: impl Into<String>) -> DatasetError {
    err_in(None, line, column, message)
}

pub(crate) fn err_in(
    file: Option<&str>,
    line: Option<u64>,
    column: Option<usize>,
    message: impl Into<String>,
) -> DatasetError {
    DatasetError {
        file: file.map(str::to_owned),
        line,
        column,
        message: message.into(),
    }
}

/// Fewest rows a dataset may have at all; the solver asks for more (twice the parameters).
pub const MIN_ROWS: usize = 3;

/// Which column holds what, by index into the row's column names.
struct Layout {
    kind: Method,
    joints: usize,
    q_cols: Vec<usize>,
    value_cols: Vec<usize>,
    label_cols: [Option<usize>; 4],
    orientation: Option<orientation::Columns>,
}

/// A layout refusal: a message and the column it is about (an index into the names).
struct LayoutError(Option<usize>, String);

fn layout(names: &[String]) -> Result<Layout, LayoutError> {
    let find = |name: &str| names.iter().position(|h| h == name);
    let mut q_cols = Vec::new();
    while let Some(c) = find(&format!("q{}", q_cols.len() + 1)) {
        q_cols.push(c);
    }
    let joints = q_cols.len();
    if joints == 0 {
        let first = names.first().map(String::as_str).unwrap_or("");
        return Err(LayoutError(
            Some(0),
            format!(
                "no joint columns: found '{first}' where q1 was expected; expected q1,...,qn,x,y,z (3D) or q1,...,qn,r (1D)"
            ),
        ));
    }
    let is_q = |h: &str| {
        h.strip_prefix('q')
            .is_some_and(|d| d.parse::<usize>().is_ok())
    };
    for (i, h) in names.iter().enumerate() {
        let sets = [&VALUE_COLUMNS[..], &LABEL_COLUMNS, &ORIENTATION_COLUMNS];
        let known = sets.iter().any(|k| k.contains(&h.as_str()));
        if h == SKIP || known || (is_q(h) && q_cols.contains(&i)) {
            continue;
        }
        let msg = if is_q(h) {
            format!("column '{h}' without the joints before it (q1..q{joints} were found)")
        } else {
            format!(
                "unknown column '{h}'; allowed are q1..qn, x,y,z (3D), r (1D), rx,ry,rz or qw,qx,qy,qz (orientation), group, pose, test, target, and '-' to skip a column"
            )
        };
        return Err(LayoutError(Some(i), msg));
    }
    for (i, h) in names.iter().enumerate() {
        if h != SKIP && names[..i].contains(h) {
            return Err(LayoutError(Some(i), format!("column '{h}' appears twice")));
        }
    }
    let (kind, value_cols) = match (find("x"), find("y"), find("z"), find("r")) {
        (Some(x), Some(y), Some(z), None) => (Method::ThreeD, vec![x, y, z]),
        (None, None, None, Some(r)) => (Method::OneD, vec![r]),
        (_, _, _, Some(r)) => {
            return Err(LayoutError(
                Some(r),
                "a file has either x,y,z (3D) or r (1D) columns, not both".into(),
            ));
        }
        (x, y, z, None) => {
            let missing: Vec<&str> = [("x", x), ("y", y), ("z", z)]
                .iter()
                .filter(|(_, c)| c.is_none())
                .map(|(n, _)| *n)
                .collect();
            let msg = if missing.len() == 3 {
                format!(
                    "after q1..q{joints} the columns need x,y,z (3D positions) or r (1D radial distances)"
                )
            } else {
                format!(
                    "missing column {}: 3D positions need x, y and z",
                    missing.join(", ")
                )
            };
            return Err(LayoutError(None, msg));
        }
    };
    Ok(Layout {
        orientation: orientation::columns(names, kind)?,
        kind,
        joints,
        q_cols,
        value_cols,
        label_cols: LABEL_COLUMNS.map(find),
    })
}

/// One field and where it came from.
struct Cell<'a> {
    text: &'a str,
    file: Option<&'a str>,
    line: u64,
    col: usize,
    delimiter: Delimiter,
}

impl Cell<'_> {
    fn error(&self, message: impl Into<String>) -> DatasetError {
        err_in(self.file, Some(self.line), Some(self.col), message)
    }

    fn number(&self, name: &str, scale: f64, hint: &str) -> Result<f64, DatasetError> {
        let t = self.text.trim();
        if t.is_empty() {
            return Err(self.error(format!("'{name}' is empty")));
        }
        let v: f64 = match t.parse() {
            Ok(v) => v,
            Err(_) => {
                return Err(self.error(match foreign_char(t, self.delimiter) {
                    Some(c) => format!(
                        "mixed delimiters: '{name}' value '{}' contains {} though the file is {}-separated",
                        truncate(t),
                        char_name(c),
                        self.delimiter
                    ),
                    None => format!("'{name}' value '{}' is not a number{hint}", truncate(t)),
                }));
            }
        };
        if !v.is_finite() {
            return Err(self.error(format!("'{name}' value '{}' is not finite", truncate(t))));
        }
        Ok(v * scale)
    }
}

fn truncate(s: &str) -> String {
    s.chars().take(40).collect()
}

/// Builds a dataset from `n` rows whose cells `cell(row, column)` gives; `line(row)` is the
/// row's line as `Dataset::lines` records it.
fn build<'a>(
    names: &[String],
    lay: &Layout,
    n: usize,
    opts: &ParseOptions,
    hint: &str,
    cell: impl Fn(usize, usize) -> Cell<'a>,
    line: impl Fn(usize) -> u64,
) -> Result<Dataset, DatasetError> {
    let mut data = Dataset {
        kind: lay.kind,
        joints: lay.joints,
        q_deg: Vec::with_capacity(n * lay.joints),
        values: Vec::with_capacity(n * lay.value_cols.len()),
        group: None,
        pose: None,
        test: None,
        target: None,
        orientation: lay.orientation.map(|_| Vec::with_capacity(n)),
        lines: Vec::with_capacity(n),
    };
    let mut labels: [Option<Vec<String>>; 4] = lay.label_cols.map(|c| c.map(|_| Vec::new()));
    let mm = opts.length_unit.mm_per_unit();
    for i in 0..n {
        for &c in &lay.q_cols {
            let at = cell(i, c);
            let v = opts.angle_unit.to_deg(at.number(&names[c], 1.0, hint)?);
            if v.abs() > 720.0 {
                return Err(at.error(format!(
                    "joint reading {v} deg is beyond +-720 deg: is the angle unit right (deg or rad)?"
                )));
            }
            data.q_deg.push(v);
        }
        for &c in &lay.value_cols {
            let at = cell(i, c);
            let v = at.number(&names[c], mm, hint)?;
            if lay.kind == Method::OneD && v <= 0.0 {
                return Err(at.error(format!("radial distance 'r' must be positive, got {v}")));
            }
            data.values.push(v);
        }
        if let (Some(cols), Some(o)) = (lay.orientation, data.orientation.as_mut()) {
            let (unit, euler) = (opts.angle_unit, opts.euler);
            o.push(orientation::read(cols, names, unit, euler, |c| cell(i, c))?);
        }
        for (col, out) in lay.label_cols.iter().zip(labels.iter_mut()) {
            if let (Some(c), Some(v)) = (col, out.as_mut()) {
                let at = cell(i, *c);
                if at.text.is_empty() {
                    return Err(at.error(format!("'{}' is empty", names[*c])));
                }
                v.push(at.text.to_string());
            }
        }
        data.lines.push(line(i));
    }
    let [group, pose, test, target] = labels;
    (data.group, data.pose, data.test, data.target) = (group, pose, test, target);
    checks::check_whole(&data, opts)?;
    // After the whole-file checks, which name a unit mistake better.
    let nv = lay.value_cols.len().max(1);
    if let Some(k) = data.values.iter().position(|v| v.abs() > MAX_LENGTH_MM) {
        let (v, c) = (data.values[k], lay.value_cols[k % nv]);
        return Err(cell(k / nv, c).error(format!(
            "'{}' value {} mm is beyond the limit of +-{MAX_LENGTH_MM} mm: is the length unit right (mm, m or in)?",
            names[c],
            crate::calib::robots::short_number(v)
        )));
    }
    Ok(data)
}

/// Parses a calibration CSV in kincal's own format. `max_rows` bounds the number of data rows.
pub fn parse_csv(bytes: &[u8], max_rows: usize) -> Result<Dataset, DatasetError> {
    parse(bytes, &ParseOptions::default(), max_rows)
}

/// Parses one file read as `opts` says. `max_rows` bounds the number of data rows.
pub fn parse(bytes: &[u8], opts: &ParseOptions, max_rows: usize) -> Result<Dataset, DatasetError> {
    let file = read_rows(bytes, opts.delimiter, None)?;
    let d = file.delimiter;
    let (names, body, hint): (Vec<String>, &[Row], &str) = match &opts.columns {
        Some(cols) => (
            cols.clone(),
            &file.rows[..],
            " (with columns given, the file must not have a header line)",
        ),
        None => match file.rows.split_first() {
            None => return Err(err(None, None, "the file is empty: expected a header line")),
            Some((h, rest)) => (
                h.fields.iter().map(|f| f.to_ascii_lowercase()).collect(),
                rest,
                "",
            ),
        },
    };
    let header_line = (opts.columns.is_none()).then(|| file.rows[0].line);
    let lay = layout(&names).map_err(|LayoutError(col, mut m)| match header_line {
        Some(l) => {
            if names[0].trim().parse::<f64>().is_ok() {
                m += " (the first line holds numbers: name the columns of a file without a \
                    header with --columns, API columns=, e.g. q1,q2,q3,q4,q5,q6,x,y,z)";
            } else if let (1, Some(c)) = (names.len(), foreign_char(&names[0], d)) {
                m += &format!(
                    " (the header line contains {} but is read as {d}-separated: is the delimiter right?)",
                    char_name(c)
                );
            }
            err(Some(l), col.map(|c| c + 1), m)
        }
        None => err(None, None, format!("columns '{}': {m}", names.join(","))),
    })?;
    if body.len() > max_rows {
        return Err(err(
            Some(body[max_rows].line),
            None,
            format!("too many rows: at most {max_rows} configurations are accepted"),
        ));
    }
    let expected = names.join(",");
    for row in body {
        check_width(row, names.len(), d, None, &expected)?;
    }
    build(
        &names,
        &lay,
        body.len(),
        opts,
        hint,
        |i, c| Cell {
            text: &body[i].fields[c],
            file: None,
            line: body[i].line,
            col: c + 1,
            delimiter: d,
        },
        |i| body[i].line,
    )
}

/// A stored dataset as it was sent: one file, or a joints file with one positions file per
/// target, and how to read them. Parsing it again gives the same dataset, with the lines of the
/// files that were sent.
#[derive(Debug, Clone, Default, PartialEq, Eq, Hash)]
pub struct Source {
    pub data: Vec<u8>,
    /// The positions files of a pair (empty: `data` is one file), target 1 first.
    pub positions: Vec<Vec<u8>>,
    pub options: ParseOptions,
}

impl Source {
    pub fn parse(&self, max_rows: usize) -> Result<Dataset, DatasetError> {
        if self.positions.is_empty() {
            return parse(&self.data, &self.options, max_rows);
        }
        let names: Vec<String> = match self.positions.len() {
            1 => vec!["positions".to_string()],
            n => (1..=n).map(|k| format!("positions {k}")).collect(),
        };
        let parts: Vec<(&str, &[u8])> = names
            .iter()
            .zip(&self.positions)
            .map(|(n, p)| (n.as_str(), p.as_slice()))
            .collect();
        parse_paired_targets(("joints", &self.data), &parts, &self.options, max_rows)
    }
}

#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_orientation;
