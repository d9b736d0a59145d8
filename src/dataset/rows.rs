//! Splitting a file into rows of fields: comma, semicolon or tab through the csv reader (quotes,
//! CRLF, a BOM), runs of whitespace by hand. Blank lines are skipped; every row keeps its line.

use super::options::Delimiter;
use super::{DatasetError, err_in};

/// One non-blank line of a file, split into trimmed fields.
#[derive(Debug, Clone)]
pub(crate) struct Row {
    pub line: u64,
    pub fields: Vec<String>,
}

/// The rows of one file and the delimiter they were split on.
#[derive(Debug, Clone)]
pub(crate) struct Rows {
    pub delimiter: Delimiter,
    pub rows: Vec<Row>,
}

/// Reads every non-blank row of `bytes`; `delimiter` `None` detects it from the first
/// non-blank line. `file` names the file in errors.
pub(crate) fn read_rows(
    bytes: &[u8],
    delimiter: Option<Delimiter>,
    file: Option<&str>,
) -> Result<Rows, DatasetError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    let Ok(text) = std::str::from_utf8(bytes) else {
        return Err(err_in(file, None, None, "the file is not UTF-8 text"));
    };
    let delimiter = delimiter.unwrap_or_else(|| {
        Delimiter::detect(text.lines().find(|l| !l.trim().is_empty()).unwrap_or(""))
    });
    let rows = match delimiter.byte() {
        None => text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
            .map(|(i, l)| Row {
                line: i as u64 + 1,
                fields: l.split_whitespace().map(str::to_owned).collect(),
            })
            .collect(),
        Some(b) => {
            let mut rdr = csv::ReaderBuilder::new()
                .has_headers(false)
                .flexible(true)
                .trim(csv::Trim::All)
                .delimiter(b)
                .from_reader(text.as_bytes());
            let lines = LineIndex::new(text);
            let mut rows = Vec::new();
            for rec in rdr.records() {
                let rec = rec.map_err(|e| csv_err(e, file, &lines))?;
                if rec.iter().all(str::is_empty) {
                    continue;
                }
                rows.push(Row {
                    line: rec.position().map(|p| lines.line(p.byte())).unwrap_or(0),
                    fields: rec.iter().map(str::to_owned).collect(),
                });
            }
            rows
        }
    };
    Ok(Rows { delimiter, rows })
}

/// Line numbers from byte offsets (the csv reader's own line count misses blank lines and
/// counts CRLF ends differently).
struct LineIndex<'a> {
    text: &'a str,
    newlines: Vec<usize>,
}

impl<'a> LineIndex<'a> {
    fn new(text: &'a str) -> Self {
        let newlines = text.match_indices('\n').map(|(i, _)| i).collect();
        LineIndex { text, newlines }
    }

    /// The line of the first non-blank character at or after `byte` (a record's start may lie
    /// before the blank lines the reader skipped).
    fn line(&self, byte: u64) -> u64 {
        let start = (byte as usize).min(self.text.len());
        let skip = self.text[start..]
            .find(|c: char| !c.is_whitespace())
            .unwrap_or(0);
        let at = start + skip;
        self.newlines.partition_point(|&n| n < at) as u64 + 1
    }
}

fn csv_err(e: csv::Error, file: Option<&str>, lines: &LineIndex) -> DatasetError {
    let line = e.position().map(|p| lines.line(p.byte()));
    let message = match e.kind() {
        csv::ErrorKind::Utf8 { .. } => "the row is not valid UTF-8 text".to_string(),
        _ => format!("malformed CSV: {e}"),
    };
    err_in(file, line, None, message)
}

/// The first character of `s` that belongs to another delimiter than `d`, if any.
pub(crate) fn foreign_char(s: &str, d: Delimiter) -> Option<char> {
    s.chars().find(|c| d.foreign().contains(c))
}

/// Refuses a row whose field count is not `width`, saying whether it mixes delimiters.
pub(crate) fn check_width(
    row: &Row,
    width: usize,
    d: Delimiter,
    file: Option<&str>,
    expected: &str,
) -> Result<(), DatasetError> {
    if row.fields.len() == width {
        return Ok(());
    }
    let got = row.fields.len();
    let mixed = row
        .fields
        .iter()
        .enumerate()
        .find_map(|(i, f)| foreign_char(f, d).map(|c| (i, c)));
    let noun = |n: usize| if n == 1 { "field" } else { "fields" };
    Err(match mixed {
        Some((i, c)) => err_in(
            file,
            Some(row.line),
            Some(i + 1),
            format!(
                "mixed delimiters: the row has {got} {} where {width} are expected ({expected}), and it contains {} though the file is {d}-separated",
                noun(got),
                char_name(c)
            ),
        ),
        None => err_in(
            file,
            Some(row.line),
            None,
            format!(
                "the row has {got} {} but {width} are expected ({expected})",
                noun(got)
            ),
        ),
    })
}

/// A character as an error message names it.
pub(crate) fn char_name(c: char) -> String {
    match c {
        '\t' => "a tab".into(),
        ' ' => "a space".into(),
        c => format!("'{c}'"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whitespace_rows_keep_their_lines_and_blank_lines_are_skipped() {
        let r = read_rows(b"1  2\t3\n\n  4 5 6  \r\n", None, None).unwrap();
        assert_eq!(r.delimiter, Delimiter::Whitespace);
        assert_eq!(r.rows.len(), 2);
        assert_eq!(
            (r.rows[1].line, r.rows[1].fields.clone()),
            (3, vec!["4".into(), "5".into(), "6".into()])
        );
    }

    #[test]
    fn semicolon_rows_are_split_by_the_csv_reader() {
        let r = read_rows(b"\xEF\xBB\xBFq1;x\r\n1 ; 2\r\n", None, None).unwrap();
        assert_eq!(r.delimiter, Delimiter::Semicolon);
        assert_eq!(r.rows[1].fields, ["1", "2"]);
    }

    #[test]
    fn a_short_row_with_another_delimiter_is_called_mixed() {
        let r = read_rows(b"1,2,3\n4;5;6\n", None, Some("a.csv")).unwrap();
        let e = check_width(&r.rows[1], 3, r.delimiter, Some("a.csv"), "q1,q2,q3").unwrap_err();
        assert_eq!((e.line, e.column), (Some(2), Some(1)));
        assert!(
            e.to_string()
                .starts_with("a.csv: line 2, column 1: mixed delimiters"),
            "{e}"
        );
    }
}
