//! A file of joint readings and a file of positions (or radial distances), paired row by row,
//! as laser-tracker software often exports them. Each file may have a header (`q1..qn` and
//! labels; `x,y,z` or `r`) or not: then the joints file is `q1..qn` and the positions file is
//! `x,y,z` (three fields) or `r` (one).

use super::options::ParseOptions;
use super::rows::{Row, Rows, check_width, read_rows};
use super::{Cell, Dataset, DatasetError, Layout, LayoutError, build, err_in, layout};
use crate::calib::kinematics::MAX_TARGETS;

/// One file of the pair, read, with its names and data rows.
struct Part<'a> {
    file: &'a str,
    rows: Rows,
    names: Vec<String>,
    header_line: Option<u64>,
    skip: usize,
}

impl Part<'_> {
    fn body(&self) -> &[Row] {
        &self.rows.rows[self.skip..]
    }
}

fn has_header(rows: &Rows) -> bool {
    rows.rows
        .first()
        .and_then(|r| r.fields.first())
        .is_some_and(|f| f.trim().parse::<f64>().is_err())
}

/// Which file of the pair: a file without a header gets its side's column names.
#[derive(Clone, Copy)]
enum Side {
    Joints,
    Positions,
}

/// A positions file without a header whose first row is neither `x,y,z` nor `r`.
#[derive(Debug, thiserror::Error)]
#[error(
    "a positions file without a header needs 3 fields per row (x,y,z) or 1 (r), this row has {0}; or give it a header line"
)]
struct HeaderlessWidth(usize);

impl Side {
    /// The names of a file without a header whose rows have `width` fields.
    fn headerless_names(self, width: usize) -> Result<Vec<String>, HeaderlessWidth> {
        match (self, width) {
            (Side::Joints, w) => Ok((1..=w).map(|i| format!("q{i}")).collect()),
            (Side::Positions, 3) => Ok(vec!["x".into(), "y".into(), "z".into()]),
            (Side::Positions, 1) => Ok(vec!["r".into()]),
            (Side::Positions, w) => Err(HeaderlessWidth(w)),
        }
    }
}

fn part<'a>(
    (file, bytes): (&'a str, &[u8]),
    opts: &ParseOptions,
    side: Side,
) -> Result<Part<'a>, DatasetError> {
    let rows = read_rows(bytes, opts.delimiter, Some(file))?;
    let Some(first) = rows.rows.first() else {
        return Err(err_in(Some(file), None, None, "the file is empty"));
    };
    let (names, header_line, skip) = if has_header(&rows) {
        let n = first
            .fields
            .iter()
            .map(|f| f.to_ascii_lowercase())
            .collect();
        (n, Some(first.line), 1)
    } else {
        let n = side
            .headerless_names(first.fields.len())
            .map_err(|e| err_in(Some(file), Some(first.line), None, e.to_string()))?;
        (n, None, 0)
    };
    Ok(Part {
        file,
        rows,
        names,
        header_line,
        skip,
    })
}

/// Parses a joints file and a positions file paired row by row; `(name, bytes)` each, the
/// names used in errors. `opts.columns` does not apply (each file has a header or none).
pub fn parse_paired(
    joints: (&str, &[u8]),
    positions: (&str, &[u8]),
    opts: &ParseOptions,
    max_rows: usize,
) -> Result<Dataset, DatasetError> {
    if opts.columns.is_some() {
        return Err(err_in(
            None,
            None,
            None,
            "columns apply to a single file; a joints file and a positions file each have a header line or none (then q1..qn, and x,y,z or r)",
        ));
    }
    let j = part(joints, opts, Side::Joints)?;
    let p = part(positions, opts, Side::Positions)?;
    check_partners(&j, &p)?;
    let names: Vec<String> = j.names.iter().chain(&p.names).cloned().collect();
    let lay = layout(&names).map_err(|e| layout_error(&j, &p, e))?;
    let jb = j.body();
    if jb.len() > max_rows {
        return Err(err_in(
            Some(j.file),
            Some(jb[max_rows].line),
            None,
            format!("too many rows: at most {max_rows} configurations are accepted"),
        ));
    }
    for pt in [&j, &p] {
        let expected = pt.names.join(",");
        for row in pt.body() {
            check_width(
                row,
                pt.names.len(),
                pt.rows.delimiter,
                Some(pt.file),
                &expected,
            )?;
        }
    }
    build_pair(&j, &p, &names, &lay, opts)
}

/// Refuses a pair whose files have not the same number of data rows, at the first row of the
/// longer one that has no partner.
fn check_partners(j: &Part, p: &Part) -> Result<(), DatasetError> {
    let (jb, pb) = (j.body(), p.body());
    if jb.len() == pb.len() {
        return Ok(());
    }
    let (long, short) = if jb.len() > pb.len() { (j, p) } else { (p, j) };
    let extra = &long.body()[short.body().len()];
    Err(err_in(
        Some(long.file),
        Some(extra.line),
        None,
        format!(
            "this row has no partner: {} has {} data rows but {} has {} (rows are paired in order)",
            long.file,
            long.body().len(),
            short.file,
            short.body().len()
        ),
    ))
}

/// A layout refusal of the pair's joined names, placed in the file its column is in.
fn layout_error(j: &Part, p: &Part, LayoutError(col, m): LayoutError) -> DatasetError {
    let jw = j.names.len();
    let (pt, c) = match col {
        Some(c) if c >= jw => (p, Some(c - jw + 1)),
        Some(c) => (j, Some(c + 1)),
        None => (j, None),
    };
    let m = match pt.header_line {
        Some(_) => m,
        None => format!(
            "{m} (the file has no header; its columns are {})",
            pt.names.join(",")
        ),
    };
    err_in(
        Some(pt.file),
        pt.header_line,
        c.filter(|_| pt.header_line.is_some()),
        m,
    )
}

/// The dataset of a checked pair: each cell read from the file its column is in.
fn build_pair(
    j: &Part,
    p: &Part,
    names: &[String],
    lay: &Layout,
    opts: &ParseOptions,
) -> Result<Dataset, DatasetError> {
    let (jb, pb, jw) = (j.body(), p.body(), j.names.len());
    build(
        names,
        lay,
        jb.len(),
        opts,
        "",
        |i, c| {
            let (pt, row, c) = if c < jw {
                (j, &jb[i], c)
            } else {
                (p, &pb[i], c - jw)
            };
            Cell {
                text: &row.fields[c],
                file: Some(pt.file),
                line: row.line,
                col: c + 1,
                delimiter: pt.rows.delimiter,
            }
        },
        |i| jb[i].line,
    )
    .map_err(|mut e| {
        // Whole-file checks have no place; say they are about the pair.
        if e.file.is_none() {
            e.message = format!("{} + {}: {}", j.file, p.file, e.message);
        }
        e
    })
}

/// Parses a joints file with one positions file per target (several reflectors measured at
/// every pose), each paired with the joints row by row. Rows come pose by pose, the targets of
/// a pose in the order of the files, labelled `1, 2, ..`; each row keeps its joints-file line.
/// One positions file is `parse_paired`.
pub fn parse_paired_targets(
    joints: (&str, &[u8]),
    positions: &[(&str, &[u8])],
    opts: &ParseOptions,
    max_rows: usize,
) -> Result<Dataset, DatasetError> {
    let mut parts = positions
        .iter()
        .map(|&p| parse_paired(joints, p, opts, max_rows))
        .collect::<Result<Vec<Dataset>, _>>()?;
    match parts.len() {
        0 => Err(err_in(None, None, None, "give at least one positions file")),
        1 => Ok(parts.remove(0)),
        _ => {
            check_targets(positions, &parts, max_rows)?;
            Ok(interleave(&parts))
        }
    }
}

/// The checks of several targets' datasets (two or more), each parsed from its positions file.
fn check_targets(
    positions: &[(&str, &[u8])],
    parts: &[Dataset],
    max_rows: usize,
) -> Result<(), DatasetError> {
    let first = &parts[0];
    if parts.len() > MAX_TARGETS {
        return Err(err_in(
            None,
            None,
            None,
            format!(
                "{} positions files: at most {MAX_TARGETS} targets are accepted",
                parts.len()
            ),
        ));
    }
    if let Some((p, d)) = positions
        .iter()
        .zip(parts)
        .find(|(_, d)| d.kind != first.kind)
    {
        return Err(err_in(
            Some(p.0),
            None,
            None,
            format!(
                "this file holds {} data but {} holds {}: every target's file must measure the same kind",
                d.kind.as_str(),
                positions[0].0,
                first.kind.as_str()
            ),
        ));
    }
    if first.kind == crate::calib::params::Method::OneD {
        return Err(err_in(
            None,
            None,
            None,
            "several positions files are several targets, but radial (1D) data measures one point, the cable's end: several targets need 3D data (x,y,z)",
        ));
    }
    let (n, t) = (first.points(), parts.len());
    if n * t > max_rows {
        return Err(err_in(
            None,
            None,
            None,
            format!(
                "too many rows: {n} poses x {t} targets = {} rows, at most {max_rows} are accepted",
                n * t
            ),
        ));
    }
    Ok(())
}

/// One dataset of the targets' datasets, pose by pose, the targets of a pose in order, each row
/// labelled with its target (`1, 2, ..`) and the first dataset's labels.
fn interleave(parts: &[Dataset]) -> Dataset {
    let first = &parts[0];
    let (n, t) = (first.points(), parts.len());
    let labels = |v: &Option<Vec<String>>, i: usize| v.as_ref().map(|l| l[i].clone());
    let mut out = Dataset {
        kind: first.kind,
        joints: first.joints,
        q_deg: Vec::with_capacity(n * t * first.joints),
        values: Vec::with_capacity(n * t * 3),
        group: first.group.as_ref().map(|_| Vec::new()),
        pose: first.pose.as_ref().map(|_| Vec::new()),
        test: first.test.as_ref().map(|_| Vec::new()),
        target: Some(Vec::with_capacity(n * t)),
        orientation: first.orientation.as_ref().map(|_| Vec::new()),
        lines: Vec::with_capacity(n * t),
    };
    for i in 0..n {
        for (k, d) in parts.iter().enumerate() {
            out.q_deg.extend_from_slice(d.q_row(i));
            out.values.extend_from_slice(&d.values[3 * i..3 * i + 3]);
            for (dst, src) in [
                (&mut out.group, &first.group),
                (&mut out.pose, &first.pose),
                (&mut out.test, &first.test),
            ] {
                if let (Some(dst), Some(l)) = (dst.as_mut(), labels(src, i)) {
                    dst.push(l);
                }
            }
            if let Some(tg) = out.target.as_mut() {
                tg.push((k + 1).to_string());
            }
            if let Some(o) = out.orientation.as_mut() {
                o.push(d.orientation.as_ref().and_then(|v| v[i]));
            }
            out.lines.push(d.lines[i]);
        }
    }
    out
}
