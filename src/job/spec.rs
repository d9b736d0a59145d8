//! What a client asks of a job (the CLI's flags, the API's body): the stage, the model or the
//! parameters, the solver and the options, with keyword enums read from any spelling.

use crate::calib::objective::Objective;
use crate::calib::params::{Method, ModelKind, Scenario};
use crate::calib::robots::{MassSpec, RobotSpec};
use crate::calib::solve::SolverKind;
use crate::calib::stage1::StartsFrom;
pub use crate::docs::build::TargetStart;
use serde::{Deserialize, Serialize};

/// Stage 2 (`identify`, the default) or Stage 1 (`assess`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    #[default]
    Identify,
    Assess,
}

/// Read from a string alone, in lowercase; anything else (null, a number) is a wrong type,
/// whatever reads it (serde_json's own enum reader calls those a syntax error).
impl<'de> Deserialize<'de> for Stage {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Word;
        impl serde::de::Visitor<'_> for Word {
            type Value = Stage;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("string or map")
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Stage, E> {
                match v {
                    "identify" => Ok(Stage::Identify),
                    "assess" => Ok(Stage::Assess),
                    _ => Err(E::unknown_variant(v, &["identify", "assess"])),
                }
            }
        }
        d.deserialize_any(Word)
    }
}

/// `model` of a job: `auto` (chosen by cross-validation in Stage 2) or a DH error model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelChoice {
    Auto,
    Kind(ModelKind),
}

impl ModelChoice {
    pub fn parse(s: &str) -> Option<Self> {
        if s.trim().eq_ignore_ascii_case("auto") {
            return Some(ModelChoice::Auto);
        }
        ModelKind::parse(s).map(ModelChoice::Kind)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            ModelChoice::Auto => "auto",
            ModelChoice::Kind(k) => k.as_str(),
        }
    }
}

/// The keywords of a job request as serde enums: written as their canonical word, read from
/// any spelling `parse` takes (any case, surrounding blanks), refused with the words to use;
/// their OpenAPI schema (named as given) lists `WORDS`, every spelling `parse` takes.
macro_rules! keyword_serde {
    ($($ty:ty => $what:literal, $choices:literal, $schema:literal, [$($word:literal),*];)*) => {$(
        impl $ty {
            /// The words `parse` takes (in any case), as the OpenAPI schema lists them.
            pub const WORDS: &[&str] = &[$($word),*];
        }

        impl Serialize for $ty {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.as_str())
            }
        }

        impl<'de> Deserialize<'de> for $ty {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let s = String::deserialize(d)?;
                <$ty>::parse(&s).ok_or_else(|| serde::de::Error::custom(keyword_error($what, &s, $choices)))
            }
        }

        impl utoipa::PartialSchema for $ty {
            fn schema() -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
                keyword_schema(Self::WORDS)
            }
        }

        impl utoipa::ToSchema for $ty {
            fn name() -> std::borrow::Cow<'static, str> {
                $schema.into()
            }
        }
    )*};
}

keyword_serde! {
    ModelChoice => "model", "auto, dh, dh- or dh--", "Model",
        ["auto", "dh", "dh-", "dh--", "dh(-)", "dh(-)(-)"];
    SolverKind => "solver", "tr or lm", "Solver",
        ["tr", "lm", "trust-region", "levenberg-marquardt"];
    Scenario => "bounds", "repaired or out-of-box", "Bounds", ["repaired", "out-of-box"];
    Objective => "objective", "distances or positions", "Objective", ["distances", "positions"];
    StartsFrom => "starts_from", "sa or uniform", "StartsFrom", ["sa", "uniform"];
    Method => "kind", "3d or 1d", "Kind", ["3d", "1d"];
}

/// A string schema that takes `words` alone.
fn keyword_schema(words: &[&str]) -> utoipa::openapi::RefOr<utoipa::openapi::schema::Schema> {
    utoipa::openapi::schema::ObjectBuilder::new()
        .schema_type(utoipa::openapi::schema::Type::String)
        .enum_values(Some(words.iter().copied()))
        .into()
}

/// "unknown model 'x': use auto, dh, dh- or dh--", with a long value cut short.
pub fn keyword_error(what: &str, given: &str, choices: &str) -> String {
    let given = given.trim();
    let shown: String = given.chars().take(40).collect();
    let more = if shown.len() < given.len() { "..." } else { "" };
    format!(
        "unknown {what} '{}{more}': use {choices}",
        shown.escape_debug()
    )
}

/// Parses a keyword given on the command line (clap's value parser).
pub fn parse_keyword<T: for<'de> Deserialize<'de>>(s: &str) -> Result<T, KeywordError> {
    T::deserialize(serde::de::value::StrDeserializer::<serde::de::value::Error>::new(s))
        .map_err(KeywordError::Unknown)
}

/// A keyword `parse_keyword` refused: serde's words, which list the keywords taken.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum KeywordError {
    #[error("{0}")]
    Unknown(serde::de::value::Error),
}

/// A robot: a preset's or saved robot's name (any case), or a robot description.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize, utoipa::ToSchema)]
#[serde(untagged)]
pub enum RobotRef {
    Name(String),
    Spec(Box<RobotSpec>),
}

/// What a client asks for; the same fields as the CLI's flags.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    pub robot: Option<RobotRef>,
    #[serde(default)]
    pub stage: Stage,
    pub params: Option<Vec<String>>,
    pub model: Option<ModelChoice>,
    #[serde(default)]
    pub calibrate_tool: bool,
    pub solver: Option<SolverKind>,
    pub bounds: Option<Scenario>,
    pub tool_bound: Option<f64>,
    /// Per-parameter half-widths of Omega (mm or degrees).
    pub bound_overrides: Option<std::collections::BTreeMap<String, f64>>,
    #[serde(default, deserialize_with = "crate::job::integral::option")]
    pub starts: Option<usize>,
    #[serde(default, deserialize_with = "crate::job::integral::option")]
    pub seed: Option<u64>,
    pub threshold: Option<f64>,
    pub starts_from: Option<StartsFrom>,
    /// 3D data: `distances` (eq. 3.9, the default) or `positions` (device frame estimated;
    /// the default with `model: auto`).
    pub objective: Option<Objective>,
    /// Stage 2: refit without the rows the outlier screen suspects.
    #[serde(default)]
    pub drop_outliers: bool,
    /// The payload (kg, centre of gravity in mm in the tool frame) behind the compliance's
    /// gravity torques, instead of the robot file's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload: Option<MassSpec>,
    /// 6D data: the stated noise of the positions (mm, default 0.02) and of the orientations
    /// (degrees, default 0.01) that weigh the two kinds of residual.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_noise_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation_noise_deg: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn keywords_read_any_spelling_and_are_written_canonically() {
        let spec: JobSpec = serde_json::from_value(json!({
            "model": " DH(-) ", "solver": "Levenberg-Marquardt", "bounds": "out_of_box",
            "objective": "POSITIONS", "starts_from": "uniform"
        }))
        .unwrap();
        assert_eq!(spec.model, Some(ModelChoice::Kind(ModelKind::DhMinus)));
        assert_eq!(spec.solver, Some(SolverKind::LevenbergMarquardt));
        let v = serde_json::to_value(&spec).unwrap();
        assert_eq!(v["model"], "dh-");
        assert_eq!(v["solver"], "lm");
        assert_eq!(v["bounds"], "out-of-box");
        assert_eq!(v["objective"], "positions");
        assert_eq!(v["starts_from"], "uniform");
        let auto: JobSpec = serde_json::from_value(json!({ "model": "Auto" })).unwrap();
        assert_eq!(auto.model, Some(ModelChoice::Auto));
    }

    #[test]
    fn a_wrong_keyword_names_the_field_and_the_words_to_use() {
        let e = serde_json::from_value::<JobSpec>(json!({ "solver": "newton" })).unwrap_err();
        assert!(
            e.to_string()
                .contains("unknown solver 'newton': use tr or lm"),
            "{e}"
        );
        let long = "x".repeat(10_000);
        let e = serde_json::from_value::<JobSpec>(json!({ "model": long })).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("unknown model 'xxxx") && msg.contains("...'"),
            "{msg}"
        );
        assert!(
            msg.len() < 200,
            "a long value is cut short: {} bytes",
            msg.len()
        );
        assert_eq!(
            parse_keyword::<Scenario>("repaired"),
            Ok(Scenario::Repaired)
        );
        assert!(
            parse_keyword::<StartsFrom>("random")
                .unwrap_err()
                .to_string()
                .contains("sa or uniform")
        );
    }
}
