//! Text that people and programs will show: names without the characters that hide or
//! reorder what is on screen, and CSV cells that a spreadsheet opens as data, not as a formula.

use std::borrow::Cow;

/// The characters that reorder text on screen (Unicode's bidi embeddings, overrides, isolates
/// and marks): kept in a name, they make a file or an entry read other than it is.
pub fn is_bidi_control(c: char) -> bool {
    matches!(c, '\u{200e}' | '\u{200f}' | '\u{061c}' | '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
}

/// Control characters (C0, DEL, C1) and bidi controls: nothing a name needs.
pub fn is_hidden(c: char) -> bool {
    c.is_control() || is_bidi_control(c)
}

/// Longest dataset name, in characters.
pub const MAX_NAME_CHARS: usize = 200;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NameError {
    #[error("a dataset name may not contain NUL (U+0000), found at character {0}")]
    Nul(usize),
    #[error("a dataset name may have at most {MAX_NAME_CHARS} characters, this one has {0}")]
    TooLong(usize),
}

/// A dataset's name as stored: control and bidi characters removed, trimmed, `fallback` when
/// nothing is left. NUL is refused rather than removed: it ends a string in C tools and is a
/// sign of a broken client.
pub fn clean_name(name: &str, fallback: &str) -> Result<String, NameError> {
    if let Some(at) = name.chars().position(|c| c == '\0') {
        return Err(NameError::Nul(at + 1));
    }
    let kept: String = name.chars().filter(|&c| !is_hidden(c)).collect();
    let kept = kept.trim();
    let n = kept.chars().count();
    if n > MAX_NAME_CHARS {
        return Err(NameError::TooLong(n));
    }
    Ok(if kept.is_empty() { fallback } else { kept }.to_owned())
}

/// The first characters by which a spreadsheet (Excel, LibreOffice, Google Sheets) takes a
/// cell for a formula or a command: `= + - @`, tab and carriage return, and their full-width
/// forms.
fn starts_a_formula(cell: &str) -> bool {
    cell.trim_start_matches(' ').starts_with([
        '=', '+', '-', '@', '\t', '\r', '\u{ff1d}', '\u{ff0b}', '\u{ff0d}', '\u{ff20}',
    ])
}

/// `cell` as a spreadsheet will show it rather than run it: a leading `'` before a cell that
/// starts like a formula (OWASP's advice). Numbers (`-12.5`, `+3e2`) are left as they are.
pub fn spreadsheet_safe(cell: &str) -> Cow<'_, str> {
    if starts_a_formula(cell) && cell.trim().parse::<f64>().is_err() {
        Cow::Owned(format!("'{cell}"))
    } else {
        Cow::Borrowed(cell)
    }
}

/// Whether any cell of CSV-like `text` (split at commas, semicolons, tabs and spaces, quotes
/// ignored) would need [`spreadsheet_safe`]. Errs on the side of yes.
pub fn has_formula_cell(text: &str) -> bool {
    text.lines().any(|line| {
        line.split([',', ';', '\t', ' '])
            .map(|c| c.trim_matches('"'))
            .any(|c| matches!(spreadsheet_safe(c), Cow::Owned(_)))
            || line.starts_with('\r')
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formulas_are_quoted_and_numbers_are_not() {
        for f in [
            "=HYPERLINK(\"http://x\",\"y\")",
            "+A1",
            "-2+3",
            "@SUM(A1)",
            "\tx",
            " =1+1",
            "＝1",
        ] {
            assert_eq!(spreadsheet_safe(f), format!("'{f}"), "{f:?}");
        }
        for n in ["-12.5", "+3e2", "0", "abc", "pose-1", "", "-inf"] {
            assert_eq!(spreadsheet_safe(n), n, "{n:?}");
        }
        assert!(has_formula_cell("q1,r\n1,2,=cmd|'/c calc'!A0\n"));
        assert!(has_formula_cell("q1;r\n1;\"@x\"\n"));
        assert!(!has_formula_cell("q1,q2,x\n-1.5,+2,3e-4\n"));
    }

    #[test]
    fn names_lose_hidden_characters_and_refuse_nul() {
        assert_eq!(
            clean_name(" cell\u{202e}vsc.exe\u{1b}[2J ", "d").unwrap(),
            "cellvsc.exe[2J"
        );
        assert_eq!(clean_name("\u{2066}\u{7}", "dataset").unwrap(), "dataset");
        assert_eq!(clean_name("a\0b", "d"), Err(NameError::Nul(2)));
        assert_eq!(
            clean_name(&"é".repeat(201), "d"),
            Err(NameError::TooLong(201))
        );
        assert_eq!(
            clean_name("Zelle 3 – Kalibrierung", "d").unwrap(),
            "Zelle 3 – Kalibrierung"
        );
    }
}
