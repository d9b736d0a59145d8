//! How to read a file that is not in kincal's own format: units, delimiter, column names.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A reading option that names nothing kincal knows: the value as given, and the choices.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum OptionError {
    #[error("unknown length unit '{0}': use mm, m or in")]
    LengthUnit(String),
    #[error("unknown angle unit '{0}': use deg or rad")]
    AngleUnit(String),
    #[error("unknown delimiter '{0}': use comma, semicolon, tab or whitespace")]
    Delimiter(String),
    /// A `columns` list with an empty entry (`entry` counts from 1).
    #[error(
        "columns '{list}': entry {entry} is empty; name every column (q1..qn, x, y, z, r, group, pose, test) or skip it with '-'"
    )]
    EmptyColumn { list: String, entry: usize },
}

/// The length unit of the positions (x, y, z) or radial distances (r) in a file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, Hash)]
#[serde(rename_all = "lowercase")]
pub enum LengthUnit {
    #[default]
    Mm,
    M,
    In,
}

impl LengthUnit {
    /// The words `from_str` takes (in any case).
    pub const WORDS: &[&str] = &["mm", "m", "in"];

    /// Millimetres per unit.
    pub fn mm_per_unit(self) -> f64 {
        match self {
            LengthUnit::Mm => 1.0,
            LengthUnit::M => 1000.0,
            LengthUnit::In => 25.4,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            LengthUnit::Mm => "mm",
            LengthUnit::M => "m",
            LengthUnit::In => "in",
        }
    }
}

impl FromStr for LengthUnit {
    type Err = OptionError;
    fn from_str(s: &str) -> Result<Self, OptionError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "mm" => Ok(LengthUnit::Mm),
            "m" => Ok(LengthUnit::M),
            "in" => Ok(LengthUnit::In),
            _ => Err(OptionError::LengthUnit(s.to_owned())),
        }
    }
}

/// The angle unit of the joint readings (and of target orientations).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, Hash)]
#[serde(rename_all = "lowercase")]
pub enum AngleUnit {
    #[default]
    Deg,
    Rad,
}

impl AngleUnit {
    /// The words `from_str` takes (in any case).
    pub const WORDS: &[&str] = &["deg", "rad"];

    /// Degrees per unit.
    pub fn deg_per_unit(self) -> f64 {
        match self {
            AngleUnit::Deg => 1.0,
            AngleUnit::Rad => 180.0 / std::f64::consts::PI,
        }
    }

    /// A value in this unit as degrees (`to_degrees` for radians, so round trips are exact).
    pub fn to_deg(self, v: f64) -> f64 {
        match self {
            AngleUnit::Deg => v,
            AngleUnit::Rad => v.to_degrees(),
        }
    }

    /// A value in degrees in this unit.
    pub fn from_deg(self, v: f64) -> f64 {
        match self {
            AngleUnit::Deg => v,
            AngleUnit::Rad => v.to_radians(),
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            AngleUnit::Deg => "deg",
            AngleUnit::Rad => "rad",
        }
    }
}

impl FromStr for AngleUnit {
    type Err = OptionError;
    fn from_str(s: &str) -> Result<Self, OptionError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "deg" => Ok(AngleUnit::Deg),
            "rad" => Ok(AngleUnit::Rad),
            _ => Err(OptionError::AngleUnit(s.to_owned())),
        }
    }
}

/// What separates the fields of a row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Hash)]
#[serde(rename_all = "lowercase")]
pub enum Delimiter {
    Comma,
    Semicolon,
    Tab,
    /// Any run of spaces and tabs.
    Whitespace,
}

impl Delimiter {
    /// The words `from_str` takes (in any case).
    #[rustfmt::skip]
    pub const WORDS: &[&str] = &[
        "comma", ",", "semicolon", ";", "tab", "\\t", "\t", "whitespace", "space",
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Delimiter::Comma => "comma",
            Delimiter::Semicolon => "semicolon",
            Delimiter::Tab => "tab",
            Delimiter::Whitespace => "whitespace",
        }
    }

    /// The byte the csv reader splits on (`None` for whitespace, split by hand).
    pub fn byte(self) -> Option<u8> {
        match self {
            Delimiter::Comma => Some(b','),
            Delimiter::Semicolon => Some(b';'),
            Delimiter::Tab => Some(b'\t'),
            Delimiter::Whitespace => None,
        }
    }

    /// The delimiter a line uses: comma, else semicolon, else tab (when no tab-separated field
    /// holds a space), else whitespace.
    pub fn detect(line: &str) -> Delimiter {
        if line.contains(',') {
            Delimiter::Comma
        } else if line.contains(';') {
            Delimiter::Semicolon
        } else if line.contains('\t') && !line.split('\t').any(|f| f.trim().contains(' ')) {
            Delimiter::Tab
        } else {
            Delimiter::Whitespace
        }
    }

    /// Characters that, inside a field, mean the row uses another delimiter.
    pub(crate) fn foreign(self) -> &'static [char] {
        match self {
            Delimiter::Comma => &[';', '\t', ' '],
            Delimiter::Semicolon => &[',', '\t', ' '],
            Delimiter::Tab => &[',', ';', ' '],
            Delimiter::Whitespace => &[',', ';'],
        }
    }
}

impl fmt::Display for Delimiter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Delimiter {
    type Err = OptionError;
    fn from_str(s: &str) -> Result<Self, OptionError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "comma" | "," => Ok(Delimiter::Comma),
            "semicolon" | ";" => Ok(Delimiter::Semicolon),
            "tab" | "\\t" | "\t" => Ok(Delimiter::Tab),
            "whitespace" | "space" => Ok(Delimiter::Whitespace),
            _ => Err(OptionError::Delimiter(s.to_owned())),
        }
    }
}

/// Column names the files may use, besides `q1..qn`.
pub const VALUE_COLUMNS: [&str; 4] = ["x", "y", "z", "r"];
/// Label columns: rows sharing a commanded position, pose, or test.
pub const LABEL_COLUMNS: [&str; 4] = ["group", "pose", "test", "target"];
/// The name of a skipped column in `columns`.
pub const SKIP: &str = "-";

/// Parses a `columns` list (`q1,...,q6,x,y,z,-,-,-`): names are checked when the layout is
/// built, so this only splits and lowercases.
pub fn parse_columns(s: &str) -> Result<Vec<String>, OptionError> {
    let cols: Vec<String> = s
        .split(',')
        .map(|c| c.trim().to_ascii_lowercase())
        .collect();
    if let Some(i) = cols.iter().position(String::is_empty) {
        return Err(OptionError::EmptyColumn {
            list: s.to_owned(),
            entry: i + 1,
        });
    }
    Ok(cols)
}

/// How to read a file: units (converted to mm and degrees while parsing), the delimiter (`None`:
/// detected from the first non-empty line), the column names of a file without a header, and
/// the Euler convention of orientation columns.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize, Hash)]
pub struct ParseOptions {
    #[serde(default)]
    pub length_unit: LengthUnit,
    #[serde(default)]
    pub angle_unit: AngleUnit,
    #[serde(default)]
    pub delimiter: Option<Delimiter>,
    #[serde(default)]
    pub columns: Option<Vec<String>>,
    /// How Euler orientation columns `rx, ry, rz` compose (`zyx` by default, the tool's).
    #[serde(default)]
    pub euler: super::EulerOrder,
}

impl ParseOptions {
    /// The units a file was converted from, `None` when it was in mm and degrees already.
    pub fn converted_from(&self) -> Option<ConvertedFrom> {
        (self.length_unit != LengthUnit::Mm || self.angle_unit != AngleUnit::Deg).then_some(
            ConvertedFrom {
                length_unit: self.length_unit,
                angle_unit: self.angle_unit,
            },
        )
    }

    /// True when a file needs nothing but kincal's own format.
    pub fn is_default(&self) -> bool {
        *self == ParseOptions::default()
    }
}

/// The units a dataset's file was in before it was converted to mm and degrees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ConvertedFrom {
    #[schema(value_type = String, example = "m")]
    pub length_unit: LengthUnit,
    #[schema(value_type = String, example = "deg")]
    pub angle_unit: AngleUnit,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_and_delimiters_parse_and_unknown_values_are_named() {
        assert_eq!("M".parse::<LengthUnit>().unwrap().mm_per_unit(), 1000.0);
        assert_eq!("in".parse::<LengthUnit>().unwrap().mm_per_unit(), 25.4);
        assert_eq!("rad".parse::<AngleUnit>().unwrap(), AngleUnit::Rad);
        let named = |e: OptionError, what: &str| e.to_string().contains(what);
        assert!(named("ft".parse::<LengthUnit>().unwrap_err(), "'ft'"));
        assert!(named("grad".parse::<AngleUnit>().unwrap_err(), "'grad'"));
        assert!(named("pipe".parse::<Delimiter>().unwrap_err(), "'pipe'"));
        assert_eq!(Delimiter::detect("1 \t3"), Delimiter::Tab);
        assert_eq!(Delimiter::detect("1 2\t3"), Delimiter::Whitespace);
        assert_eq!(Delimiter::detect("1;2"), Delimiter::Semicolon);
        assert_eq!(Delimiter::detect("1,  2"), Delimiter::Comma);
        assert_eq!(Delimiter::detect("1  2"), Delimiter::Whitespace);
        assert_eq!(parse_columns("Q1, x,-").unwrap(), ["q1", "x", "-"]);
        assert!(named(parse_columns("q1,,x").unwrap_err(), "entry 2"));
    }
}
