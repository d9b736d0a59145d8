//! The documents kincal writes: a job's result (Stage 2 `identify` or Stage 1 `assess`), its
//! validation, the calibrated model, the exports, the target corrections and the pose plan.
//! Each is one type, built once (`build`, `crate::job::post`) and rendered at the edge: the
//! CLI's `--json`, the stored job result, the text tables, the HTML report and the OpenAPI
//! schema all read these.
//!
//! The JSON shape is the one kincal has always written (same field names, `null` where a number
//! is not finite: `finite`); fields added over time default when an older stored result lacks
//! them. Units: mm and degrees.

pub mod build;
mod calibrated;
pub mod finite;
pub mod plan;
pub mod render;
pub mod residuals;
pub mod table;
mod validation;

pub use calibrated::{
    CalibratedRobot, CorrectionDoc, CorrectionRow, DhTableDoc, PredictionDoc, PredictionPoint,
    PulseAxisDoc, PulsesDoc,
};
pub use validation::{
    AlignmentDoc, ErrorStatsDoc, GroupDeviationDoc, Improvement1dDoc, ImprovementDoc,
    IsoComparisonDoc, IsoPoseDoc, IsoReportDoc, Radial1dDoc, RigidTransformDoc, TestStatsDoc,
    Validation1dDoc, Validation3dDoc, ValidationDoc,
};

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// A refusal to read a result document, naming the field and its place where there is one.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// Not JSON (or not an object).
    #[error("{0}")]
    Json(#[from] serde_json::Error),
    /// A field of the wrong shape: its path, e.g. `calibrated_robot.joints[0].alpha`.
    #[error("{path}: {source}")]
    Field {
        path: String,
        source: serde_json::Error,
    },
    #[error("stage: unknown stage '{0}': a result is identify (Stage 2) or assess (Stage 1)")]
    UnknownStage(String),
    #[error("stage: missing (identify or assess)")]
    MissingStage,
}

/// A finished job's result; `stage` tells which document it is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "stage", rename_all = "lowercase")]
pub enum ResultDoc {
    /// Stage 2: the identified parameters (`kincal calibrate --json`).
    Identify(Box<Stage2Doc>),
    /// Stage 1: which parameters the data can identify (`--stage assess --json`).
    Assess(Box<Stage1Doc>),
}

impl ResultDoc {
    /// Reads a stored result or a `--json` file. Unlike plain `serde_json::from_str` (which
    /// buffers a tagged document and loses the place), a refusal names the field and its line
    /// and column, e.g. "calibrated_robot.joints: invalid type: ... at line 1 column 812".
    pub fn from_json(text: &str) -> Result<ResultDoc, ReadError> {
        #[derive(Deserialize)]
        struct Tag {
            stage: Option<String>,
        }
        let tag: Tag = serde_json::from_str(text)?;
        fn read<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, ReadError> {
            let de = &mut serde_json::Deserializer::from_str(text);
            serde_path_to_error::deserialize(de).map_err(|e| {
                let path = e.path().to_string();
                let source = e.into_inner();
                if path == "." {
                    ReadError::Json(source)
                } else {
                    ReadError::Field { path, source }
                }
            })
        }
        match tag.stage.as_deref() {
            Some("identify") => read(text).map(|d| ResultDoc::Identify(Box::new(d))),
            Some("assess") => read(text).map(|d| ResultDoc::Assess(Box::new(d))),
            Some(other) => Err(ReadError::UnknownStage(
                other
                    .chars()
                    .take(40)
                    .collect::<String>()
                    .escape_debug()
                    .to_string(),
            )),
            None => Err(ReadError::MissingStage),
        }
    }

    /// The Stage 2 document, if this is one.
    pub fn stage2(&self) -> Option<&Stage2Doc> {
        match self {
            ResultDoc::Identify(d) => Some(d),
            ResultDoc::Assess(_) => None,
        }
    }

    pub fn robot(&self) -> &str {
        match self {
            ResultDoc::Identify(d) => &d.robot,
            ResultDoc::Assess(d) => &d.robot,
        }
    }

    /// Warnings (not refusals) about the data, e.g. rows outside the joint limits.
    pub fn warnings(&self) -> &[String] {
        match self {
            ResultDoc::Identify(d) => &d.warnings,
            ResultDoc::Assess(d) => &d.warnings,
        }
    }

    pub fn warnings_mut(&mut self) -> &mut Vec<String> {
        match self {
            ResultDoc::Identify(d) => &mut d.warnings,
            ResultDoc::Assess(d) => &mut d.warnings,
        }
    }
}

fn distances() -> String {
    "distances".into()
}

/// The Stage 2 result: estimates, fit, the calibrated robot, outlier screen and validation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Stage2Doc {
    /// `3d` (positions) or `1d` (radial distances).
    pub method: String,
    pub robot: String,
    /// `dh`, `dh-`, `dh--` or `auto`; `null` when the parameters were listed by name.
    pub model: Option<String>,
    pub calibrate_tool: bool,
    /// `tr` or `lm`.
    pub solver: String,
    /// `repaired` or `out-of-box`.
    pub bounds: String,
    /// `distances` (eq. 3.9), `positions` or `radial`.
    #[serde(default = "distances")]
    pub objective: String,
    /// Rows fitted (after `drop_outliers`, the rows kept).
    pub points: usize,
    pub residuals: usize,
    pub parameters: Vec<Estimate>,
    pub rms_before_mm: f64,
    pub rms_after_mm: f64,
    pub max_before_mm: f64,
    pub max_after_mm: f64,
    /// `null` when not finite (no degrees of freedom left).
    #[serde(with = "finite", default = "finite::nan")]
    #[schema(nullable)]
    pub sigma_mm: f64,
    pub iterations: usize,
    pub evaluations: usize,
    pub termination: String,
    pub converged: bool,
    /// Mean squared residual (mm²) after each iteration.
    #[serde(default)]
    pub cost_history: Vec<f64>,
    /// Correlation of the estimates (and the device frame or encoder), `null` where undefined.
    #[serde(default, with = "finite")]
    #[schema(value_type = Vec<Vec<Option<f64>>>)]
    pub correlation: Vec<Vec<f64>>,
    /// The pairs of `correlation` at or beyond 0.9 in magnitude, strongest first.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub correlated: Vec<Correlated>,
    /// The calibrated robot as a robot file; `null` when it could not be tabulated.
    #[serde(default)]
    pub calibrated_robot: Option<CalibratedRobot>,
    #[serde(default)]
    pub point_residuals_before_mm: Vec<f64>,
    #[serde(default)]
    pub point_residuals_after_mm: Vec<f64>,
    #[serde(default)]
    pub elapsed_ms: f64,
    /// The data's targets (reflectors), in order; the first is the tool point.
    #[serde(default)]
    pub targets: Vec<TargetDoc>,
    /// 3D data with the positions objective: the measuring device's frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<FrameDoc>,
    /// 1D data: the encoder's position.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoder: Option<EncoderDoc>,
    /// The calibration on held-out data, when the job had some.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation: Option<ValidationDoc>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outlier_screen: Option<OutlierScreen>,
    /// The rows the screen suspects.
    #[serde(default)]
    pub outliers: Vec<OutlierRow>,
    /// File lines left out of the fit (`drop_outliers`).
    #[serde(default)]
    pub dropped_lines: Vec<u64>,
    #[serde(default)]
    pub drop_outliers: bool,
    /// `model: auto`: what was tried and why the choice.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub auto: Option<AutoDoc>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// 6D data: the orientation error of the fitted rows (the RMS fields are positions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation_fit: Option<OrientationFit>,
}

/// One estimated parameter, in its unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Estimate {
    pub name: String,
    /// `mm` or `deg`.
    pub unit: String,
    pub nominal: f64,
    pub estimate: f64,
    pub delta: f64,
    /// `null` when not finite (the data does not determine the parameter).
    #[serde(with = "finite", default = "finite::nan")]
    #[schema(nullable)]
    pub std_error: f64,
    pub at_bound: bool,
}

/// A point or offset, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Xyz {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// One target of the data: label, parameter names, start offset and where it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TargetDoc {
    pub target: String,
    pub parameters: Vec<String>,
    pub start: Xyz,
    pub start_from: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibrated: Option<Xyz>,
}

/// The measuring device's frame in the robot base frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FrameDoc {
    pub note: String,
    pub values: Vec<FrameValue>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FrameValue {
    pub name: String,
    pub unit: String,
    pub value: f64,
    #[serde(with = "finite", default = "finite::nan")]
    #[schema(nullable)]
    pub std_error: f64,
}

/// The encoder's position (mm, robot base frame), 1D data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EncoderDoc {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    #[serde(with = "finite")]
    #[schema(value_type = [Option<f64>; 3])]
    pub std_error: [f64; 3],
    pub at_bound: bool,
}

/// The outlier screen's rule and numbers; only `rule` when the data was not screened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct OutlierScreen {
    pub rule: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub basis: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threshold_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower_threshold_mm: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub residuals_mm: Option<Vec<f64>>,
    /// After `drop_outliers`: the fit before the suspects were dropped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_fit: Option<FirstFit>,
}

/// The orientation error (the angle between the model's and the measured tool frame) of the
/// fitted rows with an orientation, degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct OrientationFit {
    pub rows: usize,
    pub rms_before_deg: f64,
    pub max_before_deg: f64,
    pub rms_after_deg: f64,
    pub max_after_deg: f64,
}

/// The fit with every row, and how each estimate moved in the refit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct FirstFit {
    pub points: usize,
    pub rms_before_mm: f64,
    pub rms_after_mm: f64,
    pub max_after_mm: f64,
    #[serde(with = "finite", default = "finite::nan")]
    #[schema(nullable)]
    pub sigma_mm: f64,
    pub parameters: Vec<Estimate>,
    pub changes: Vec<EstimateChange>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub validation_rms_mm: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct EstimateChange {
    pub name: String,
    pub unit: String,
    pub first_fit: f64,
    pub refit: f64,
    pub change: f64,
    pub change_in_std_errors: Option<f64>,
}

/// A suspected row: its file line, 0-based row, residual and whether its whole pose is suspect.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct OutlierRow {
    pub line: u64,
    pub row: usize,
    pub residual_mm: f64,
    pub whole_pose: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<String>,
}

/// What `model: auto` tried and why it chose what it chose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct AutoDoc {
    pub chosen: String,
    pub parameters: Vec<String>,
    pub reason: String,
    pub folds: usize,
    pub poses: usize,
    /// The chosen candidate's; `null` when not finite.
    #[serde(with = "finite", default = "finite::nan")]
    #[schema(nullable)]
    pub cv_rms_mm: f64,
    pub rule: String,
    pub candidates: Vec<AutoCandidate>,
    pub widened_bounds: Vec<WidenedBound>,
    pub below_points_rule: Option<BelowPointsRule>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct AutoCandidate {
    pub name: String,
    pub parameters: Vec<String>,
    pub unknowns: usize,
    /// `null` when a fold failed (`note` says why).
    #[serde(with = "finite", default)]
    pub cv_rms_mm: Option<f64>,
    pub fold_rms_mm: Vec<f64>,
    pub note: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct WidenedBound {
    pub name: String,
    pub unit: String,
    pub from: f64,
    pub to: f64,
}

/// Fewer poses than twice the unknowns (§4.3), accepted by cross-validation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct BelowPointsRule {
    pub unknowns: usize,
    pub poses: usize,
    pub poses_the_rule_needs: usize,
    pub short_by: usize,
    pub note: String,
}

/// The Stage 1 assessment: the spread of each parameter over many starts, and the Jacobian's
/// view of what the data can identify.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Stage1Doc {
    pub method: String,
    #[serde(default = "distances")]
    pub objective: String,
    pub robot: String,
    pub starts: usize,
    /// `sa` or `uniform`.
    pub starts_from: String,
    pub seed: u64,
    pub threshold: f64,
    pub parameters: Vec<Spread>,
    pub flagged: Vec<String>,
    pub solutions: Vec<Stage1Solution>,
    pub mean_tr_iterations: f64,
    pub identifiability: IdentifiabilityDoc,
    pub identifiability_at_solution: IdentifiabilityDoc,
    pub agreement: Agreement,
    #[serde(default)]
    pub elapsed_ms: f64,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
}

/// One parameter over the starts, in its unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Spread {
    pub name: String,
    pub unit: String,
    pub nominal: f64,
    pub mean: f64,
    pub variance: f64,
    pub min: f64,
    pub max: f64,
    pub flagged: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Stage1Solution {
    pub cost: f64,
    pub start_cost: f64,
    pub iterations: usize,
    pub evaluations: usize,
}

/// The identification Jacobian's SVD, by parameter name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct IdentifiabilityDoc {
    pub rank: usize,
    /// `null` when infinite (a rank-deficient Jacobian).
    #[serde(with = "finite", default = "finite::nan")]
    #[schema(nullable)]
    pub condition_number: f64,
    pub singular_values: Vec<f64>,
    pub unidentifiable: Vec<String>,
    pub dependent_groups: Vec<Vec<String>>,
    pub recommended: Vec<String>,
    /// Pairs among the recommended parameters whose estimates correlate strongly (|rho| >=
    /// 0.9): the data tell them apart only weakly.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub correlated: Vec<Correlated>,
}

/// Two estimates that correlate strongly: the data determine a combination of them well and
/// each alone poorly (a pose-dependent term and its joint's offset over a narrow joint range).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Correlated {
    pub a: String,
    pub b: String,
    pub rho: f64,
}

/// Where the variance test and the Jacobian agree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Agreement {
    pub agrees: bool,
    pub flagged_not_in_jacobian: Vec<String>,
    pub in_dependency_not_flagged: Vec<String>,
    pub note: String,
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;
    use utoipa::OpenApi;

    /// The schemas of the result documents, as the OpenAPI document derives them.
    fn schemas() -> Value {
        #[derive(OpenApi)]
        #[openapi(components(schemas(ResultDoc)))]
        struct Documents;
        let mut doc = serde_json::to_value(Documents::openapi()).unwrap();
        doc["components"]["schemas"].take()
    }

    #[test]
    fn a_broken_result_is_refused_with_the_field_line_and_column() {
        let path = format!(
            "{}/tests/fixtures/results/stage2_3d.json",
            env!("CARGO_MANIFEST_DIR")
        );
        let text = std::fs::read_to_string(path).unwrap();
        let doc = ResultDoc::from_json(&text).unwrap();
        assert_eq!(doc.robot(), "MH5-Hi");
        let broken = text.replacen("\"rms_after_mm\":", "\"rms_after_mm\":\"x\",\"_\":", 1);
        let e = ResultDoc::from_json(&broken).unwrap_err().to_string();
        assert!(
            e.starts_with("outlier_screen.first_fit.rms_after_mm: invalid type: string \"x\"")
                && e.contains("at line 1 column"),
            "{e}"
        );
        let nested = text.replacen("\"alpha\":", "\"alpha\":\"ninety\",\"_\":", 1);
        let e = ResultDoc::from_json(&nested).unwrap_err().to_string();
        assert!(
            e.starts_with("calibrated_robot.joints[0].alpha: invalid type"),
            "{e}"
        );
        let e = ResultDoc::from_json(r#"{"stage": "plan"}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown stage 'plan'"), "{e}");
        assert!(
            ResultDoc::from_json("{}")
                .unwrap_err()
                .to_string()
                .contains("stage: missing")
        );
        assert!(ResultDoc::from_json("[1,").is_err());
    }

    /// Every field a stored result has is a property of its schema, so the schema is the shape.
    #[test]
    fn the_schemas_name_every_field_of_a_stored_result() {
        let schemas = schemas();
        for (file, schema) in [("stage2_3d", "Stage2Doc"), ("stage1", "Stage1Doc")] {
            let path = format!(
                "{}/tests/fixtures/results/{file}.json",
                env!("CARGO_MANIFEST_DIR")
            );
            let stored: Value =
                serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
            let props = schemas[schema]["properties"]
                .as_object()
                .unwrap_or_else(|| panic!("{schema} has no properties"));
            for key in stored.as_object().unwrap().keys() {
                assert!(
                    key == "stage" || props.contains_key(key),
                    "{schema} lacks {key}"
                );
            }
            let required = schemas[schema]["required"].to_string();
            assert!(required.contains("\"parameters\""), "{schema}: {required}");
        }
    }
}
