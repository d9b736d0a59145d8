//! Reading data files on the command line: units, delimiter, columns, and pairs of files.

use crate::dataset::{
    AngleUnit, Dataset, Delimiter, EulerOrder, LengthUnit, ParseOptions, parse, parse_columns,
    parse_paired_targets,
};
use anyhow::{Context, Result};
use clap::Args;
use std::path::{Path, PathBuf};

/// How the data files are written (all of them: --data or --joints/--positions, and
/// --validate or --validate-joints/--validate-positions).
#[derive(Args, Debug, Clone)]
pub struct FileArgs {
    /// Unit of x, y, z or r in the files: mm, m or in (converted to mm).
    #[arg(long, default_value = "mm", value_name = "mm|m|in")]
    pub length_unit: LengthUnit,
    /// Unit of the joint readings (and of orientation angles rx, ry, rz) in the files: deg or
    /// rad (converted to degrees).
    #[arg(long, default_value = "deg", value_name = "deg|rad")]
    pub angle_unit: AngleUnit,
    /// Field separator: comma, semicolon, tab or whitespace (default: detected from the first
    /// non-blank line).
    #[arg(long, value_name = "comma|semicolon|tab|whitespace")]
    pub delimiter: Option<Delimiter>,
    /// Column names of a --data file without a header, e.g. q1,q2,q3,q4,q5,q6,x,y,z,-,-,-
    /// ('-' skips a column); also for --validate unless --validate-columns is given.
    #[arg(long, value_name = "NAMES")]
    pub columns: Option<String>,
    /// How orientation columns rx, ry, rz compose: zyx (R = Rz(rz) Ry(ry) Rx(rx), the tool's
    /// convention), xyz (R = Rx(rx) Ry(ry) Rz(rz)) or zyz (R = Rz(rx) Ry(ry) Rz(rz)).
    #[arg(long, default_value = "zyx", value_name = "zyx|xyz|zyz")]
    pub euler: EulerOrder,
    /// Unit of lengths in the --validate file(s), if not --length-unit's.
    #[arg(long, value_name = "mm|m|in")]
    pub validate_length_unit: Option<LengthUnit>,
    /// Unit of joint readings in the --validate file(s), if not --angle-unit's.
    #[arg(long, value_name = "deg|rad")]
    pub validate_angle_unit: Option<AngleUnit>,
    /// Column names of a --validate file without a header ('header': it has one, whatever
    /// --columns says).
    #[arg(long, value_name = "NAMES|header")]
    pub validate_columns: Option<String>,
}

impl FileArgs {
    /// The options for the calibration file (`validation` false) or the validation file.
    pub fn options(&self, validation: bool) -> Result<ParseOptions> {
        let cols = match (validation, self.validate_columns.as_deref()) {
            (true, Some(c)) if c.trim().eq_ignore_ascii_case("header") => None,
            (true, Some(c)) => Some(c),
            _ => self.columns.as_deref(),
        };
        Ok(ParseOptions {
            length_unit: match self.validate_length_unit {
                Some(u) if validation => u,
                _ => self.length_unit,
            },
            angle_unit: match self.validate_angle_unit {
                Some(u) if validation => u,
                _ => self.angle_unit,
            },
            delimiter: self.delimiter,
            euler: self.euler,
            columns: cols
                .map(parse_columns)
                .transpose()
                .map_err(anyhow::Error::msg)?,
        })
    }
}

fn read(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))
}

/// Reads one file, or a joints file and positions files (one per target) paired row by row.
pub fn read_dataset(
    file: Option<&PathBuf>,
    pair: (Option<&PathBuf>, &[PathBuf]),
    opts: &ParseOptions,
    max_rows: usize,
) -> Result<Option<Dataset>> {
    match (file, pair) {
        (Some(f), _) => parse(&read(f)?, opts, max_rows)
            .map(Some)
            .map_err(|e| anyhow::anyhow!("{}: {e}", f.display())),
        (None, (Some(j), ps)) if !ps.is_empty() => {
            let jn = j.display().to_string();
            let names: Vec<String> = ps.iter().map(|p| p.display().to_string()).collect();
            let bytes = ps.iter().map(|p| read(p)).collect::<Result<Vec<_>>>()?;
            let parts: Vec<(&str, &[u8])> = names
                .iter()
                .zip(&bytes)
                .map(|(n, b)| (n.as_str(), b.as_slice()))
                .collect();
            parse_paired_targets((&jn, &read(j)?), &parts, opts, max_rows)
                .map(Some)
                .map_err(anyhow::Error::from)
        }
        (None, (Some(_), _)) => anyhow::bail!("a joints file needs its positions file"),
        (None, (None, ps)) if !ps.is_empty() => {
            anyhow::bail!("a positions file needs its joints file")
        }
        (None, (None, _)) => Ok(None),
    }
}
