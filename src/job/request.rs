//! A job request: the `JobSpec` fields plus the dataset references, parsed, checked against the
//! caps below and trimmed, then stored re-serialised (`JobRequest::to_json`), never as the raw
//! body. The API handler takes it whole; the worker reads the stored one back the same way.

use crate::calib::robots::short_number;
use crate::job::spec::{JobSpec, RobotRef};
use serde_json::{Map, Value};

/// Longest robot name or parameter name, in characters (the keywords model, solver, bounds,
/// objective and starts_from are enums).
pub const MAX_NAME_CHARS: usize = 64;
/// Most entries in `params` or `bound_overrides` (a 12-joint robot has 54 parameters).
pub const MAX_PARAMS: usize = 200;
/// Largest `tool_bound`, in mm.
pub const MAX_TOOL_BOUND_MM: f64 = 1_000.0;
/// Largest half-width in `bound_overrides`, in mm or degrees.
pub const MAX_BOUND: f64 = 1_000.0;

/// Why a job request is refused; the message names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    #[error("the job request must be a JSON object")]
    NotAnObject,
    #[error("missing field `dataset_id` (the id POST /api/datasets returned)")]
    NoDataset,
    #[error(
        "`{field}` must be a dataset id (the UUID string POST /api/datasets returned), found {found}"
    )]
    NotAnId { field: &'static str, found: String },
    /// A field the `JobSpec` reader refused: its path and serde's words.
    #[error("{0}")]
    Field(String),
    #[error("{field}: {given} characters, more than the limit of {MAX_NAME_CHARS}")]
    TooLong { field: String, given: usize },
    #[error("{field}: {given} entries, more than the limit of {MAX_PARAMS}")]
    TooMany { field: &'static str, given: usize },
    #[error("tool_bound: {} mm is beyond the limit of {MAX_TOOL_BOUND_MM} mm", short_number(*.0))]
    ToolBound(f64),
    #[error(
        "bound_overrides.{name}: {} is beyond the limit of {MAX_BOUND} (mm, or degrees for an angle)",
        short_number(*.value)
    )]
    Bound { name: String, value: f64 },
}

#[derive(Debug, Clone)]
pub struct JobRequest {
    /// Public ids (UUIDs), as `POST /api/datasets` returned them.
    pub dataset_id: uuid::Uuid,
    pub validation_dataset_id: Option<uuid::Uuid>,
    pub spec: JobSpec,
}

/// Read through `split`, so a body and a stored request get the same checks and messages.
impl<'de> serde::Deserialize<'de> for JobRequest {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let body = Value::deserialize(d)?;
        split(&body).map_err(serde::de::Error::custom)
    }
}

/// Takes the dataset ids out of a request body and reads the rest as a `JobSpec`; the error
/// says which field is wrong.
pub fn split(body: &Value) -> Result<JobRequest, RequestError> {
    let Value::Object(obj) = body else {
        return Err(RequestError::NotAnObject);
    };
    let mut rest: Map<String, Value> = obj.clone();
    let dataset_id = match rest.remove("dataset_id") {
        None | Some(Value::Null) => return Err(RequestError::NoDataset),
        Some(v) => id_field("dataset_id", &v)?,
    };
    let validation_dataset_id = match rest.remove("validation_dataset_id") {
        None | Some(Value::Null) => None,
        Some(v) => Some(id_field("validation_dataset_id", &v)?),
    };
    let spec: JobSpec = serde_path_to_error::deserialize(Value::Object(rest)).map_err(|e| {
        let path = e.path().to_string();
        RequestError::Field(if path == "." {
            e.into_inner().to_string()
        } else {
            format!("{path}: {}", e.into_inner())
        })
    })?;
    let mut spec = spec;
    normalise(&mut spec)?;
    Ok(JobRequest {
        dataset_id,
        validation_dataset_id,
        spec,
    })
}

impl JobRequest {
    /// The request as stored and shown: the checked, trimmed fields re-serialised, absent
    /// ones left out.
    pub fn to_json(&self) -> Value {
        let mut obj = match serde_json::to_value(&self.spec) {
            Ok(Value::Object(m)) => m,
            _ => Map::new(),
        };
        obj.retain(|_, v| !v.is_null());
        obj.insert(
            "dataset_id".into(),
            Value::from(self.dataset_id.to_string()),
        );
        if let Some(v) = self.validation_dataset_id {
            obj.insert("validation_dataset_id".into(), Value::from(v.to_string()));
        }
        Value::Object(obj)
    }
}

/// Trims every string of the request and checks the caps on strings, lists and bounds; the
/// error names the field and the cap.
fn normalise(spec: &mut JobSpec) -> Result<(), RequestError> {
    match &mut spec.robot {
        Some(RobotRef::Name(n)) => trim_field("robot", n)?,
        Some(RobotRef::Spec(r)) => trim_field("robot.name", &mut r.name)?,
        None => {}
    }
    if let Some(p) = &mut spec.params {
        if p.len() > MAX_PARAMS {
            return Err(RequestError::TooMany {
                field: "params",
                given: p.len(),
            });
        }
        for (i, name) in p.iter_mut().enumerate() {
            trim_field(&format!("params[{i}]"), name)?;
        }
    }
    if let Some(t) = spec.tool_bound
        && t.is_finite()
        && t > MAX_TOOL_BOUND_MM
    {
        return Err(RequestError::ToolBound(t));
    }
    if let Some(o) = spec.bound_overrides.take() {
        if o.len() > MAX_PARAMS {
            return Err(RequestError::TooMany {
                field: "bound_overrides",
                given: o.len(),
            });
        }
        let mut trimmed = std::collections::BTreeMap::new();
        for (mut name, v) in o {
            trim_field("bound_overrides", &mut name)?;
            if v.is_finite() && v.abs() > MAX_BOUND {
                return Err(RequestError::Bound { name, value: v });
            }
            trimmed.insert(name, v);
        }
        spec.bound_overrides = Some(trimmed);
    }
    Ok(())
}

/// Trims `v` in place; at most `MAX_NAME_CHARS` characters may remain.
fn trim_field(field: &str, v: &mut String) -> Result<(), RequestError> {
    let t = v.trim();
    let n = t.chars().count();
    if n > MAX_NAME_CHARS {
        return Err(RequestError::TooLong {
            field: field.to_owned(),
            given: n,
        });
    }
    if t.len() != v.len() {
        *v = t.to_owned();
    }
    Ok(())
}

fn id_field(name: &'static str, v: &Value) -> Result<uuid::Uuid, RequestError> {
    let shown = || {
        let s = v.to_string();
        let cut: String = s.chars().take(60).collect();
        if cut.len() < s.len() {
            format!("{cut}...")
        } else {
            cut
        }
    };
    v.as_str()
        .and_then(|s| uuid::Uuid::parse_str(s.trim()).ok())
        .ok_or_else(|| RequestError::NotAnId {
            field: name,
            found: shown(),
        })
}

/// The OpenAPI schema of a job request (`JobRequest` is parsed by hand, so it has no derived
/// schema). Schema only: never built; `the_schema_names_every_field_the_parser_takes` keeps
/// its field names equal to what `split` accepts. Keywords are read in any case.
#[allow(dead_code)]
#[derive(utoipa::ToSchema)]
#[schema(as = JobRequest, example = json!({
    "dataset_id": "0193b6f2-5c1e-7a41-9d0e-2f6c8b1a4e77", "robot": "HP20D", "model": "dh-",
    "calibrate_tool": true
}))]
pub struct JobRequestSchema {
    /// The calibration data: the id (a UUID) `POST /api/datasets` returned.
    dataset_id: uuid::Uuid,
    /// Held-out data scored after a Stage 2 fit (a dataset's UUID).
    validation_dataset_id: Option<uuid::Uuid>,
    robot: RobotRefSchema,
    /// `identify` (Stage 2, the default) or `assess` (Stage 1).
    #[schema(default = "identify")]
    stage: Option<StageSchema>,
    /// Parameter names to estimate (`d1`, `a2`, `theta3`, `tool_x`, `tool2_x`...); give this
    /// or `model`, not both.
    #[schema(max_items = 200)]
    params: Option<Vec<String>>,
    /// An error model (chapter 3.1), or `auto` (Stage 2: chosen by cross-validation).
    model: Option<ModelSchema>,
    /// With `model`: calibrate the tool too.
    #[schema(default = false)]
    calibrate_tool: Option<bool>,
    /// `tr` (trust region, the default) or `lm` (Levenberg-Marquardt).
    solver: Option<SolverSchema>,
    /// The bounds Omega: `repaired` (the default) or `out-of-box`.
    bounds: Option<BoundsSchema>,
    /// Half-width of Omega for the tool offsets, mm (default 10).
    #[schema(minimum = 0.0, exclusive_minimum = 0.0, maximum = 1000.0)]
    tool_bound: Option<f64>,
    /// Per-parameter half-widths of Omega, mm or degrees (at most 200 entries).
    #[schema(value_type = Option<std::collections::HashMap<String, f64>>)]
    bound_overrides: Option<std::collections::BTreeMap<String, f64>>,
    /// Stage 1: the number of starts (default 50; at least 2 to measure a variance).
    #[schema(minimum = 1, maximum = 1000)]
    starts: Option<u32>,
    /// Stage 1: the random seed (stored with the job, so a run can be repeated).
    seed: Option<u64>,
    /// Stage 1: the variance (unit squared) above which a parameter is flagged (default 0.1).
    #[schema(minimum = 0.0, exclusive_minimum = 0.0)]
    threshold: Option<f64>,
    /// Stage 1: where the starts come from, `sa` (simulated annealing, the default) or `uniform`.
    starts_from: Option<StartsFromSchema>,
    /// 3D data: `distances` (eq. 3.9, the default) or `positions`.
    objective: Option<ObjectiveSchema>,
    /// Stage 2: refit without the rows the outlier screen suspects.
    #[schema(default = false)]
    drop_outliers: Option<bool>,
}

/// A robot: a preset's or saved robot's name (any case), or a robot description.
#[allow(dead_code)]
#[derive(utoipa::ToSchema)]
#[serde(untagged)]
#[schema(as = RobotRef)]
pub enum RobotRefSchema {
    Name(String),
    Spec(crate::calib::robots::RobotSpec),
}

#[allow(dead_code)]
#[derive(utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(as = Stage)]
pub enum StageSchema {
    Identify,
    Assess,
}

#[allow(dead_code)]
#[derive(utoipa::ToSchema)]
#[schema(as = Model)]
pub enum ModelSchema {
    #[serde(rename = "auto")]
    Auto,
    #[serde(rename = "dh")]
    Dh,
    #[serde(rename = "dh-")]
    DhMinus,
    #[serde(rename = "dh--")]
    DhMinusMinus,
    #[serde(rename = "dh(-)")]
    DhMinusSpelt,
    #[serde(rename = "dh(-)(-)")]
    DhMinusMinusSpelt,
}

#[allow(dead_code)]
#[derive(utoipa::ToSchema)]
#[schema(as = Solver)]
pub enum SolverSchema {
    #[serde(rename = "tr")]
    Tr,
    #[serde(rename = "lm")]
    Lm,
    #[serde(rename = "trust-region")]
    TrustRegion,
    #[serde(rename = "levenberg-marquardt")]
    LevenbergMarquardt,
}

#[allow(dead_code)]
#[derive(utoipa::ToSchema)]
#[schema(as = Bounds)]
pub enum BoundsSchema {
    #[serde(rename = "repaired")]
    Repaired,
    #[serde(rename = "out-of-box")]
    OutOfBox,
}

#[allow(dead_code)]
#[derive(utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(as = Objective)]
pub enum ObjectiveSchema {
    Distances,
    Positions,
}

#[allow(dead_code)]
#[derive(utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
#[schema(as = StartsFrom)]
pub enum StartsFromSchema {
    Sa,
    Uniform,
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use std::collections::BTreeSet;
    use utoipa::PartialSchema;

    fn schema_fields() -> (BTreeSet<String>, BTreeSet<String>) {
        let s = serde_json::to_value(JobRequestSchema::schema()).unwrap();
        let props = s["properties"]
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        let required = s["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_owned())
            .collect();
        (props, required)
    }

    /// A request with every field set, as the parser takes it.
    fn full() -> Value {
        json!({
            "dataset_id": "0193b6f2-5c1e-7a41-9d0e-2f6c8b1a4e77",
            "validation_dataset_id": "0193b6f2-5c1e-7a41-9d0e-2f6c8b1a4e78",
            "robot": "HP20D", "stage": "assess",
            "params": ["a1"], "model": "dh-", "calibrate_tool": true, "solver": "lm",
            "bounds": "out-of-box", "tool_bound": 5.0, "bound_overrides": {"a1": 1.0},
            "starts": 4, "seed": 7, "threshold": 0.5, "starts_from": "uniform",
            "objective": "positions", "drop_outliers": true,
        })
    }

    #[test]
    fn the_schema_names_every_field_the_parser_takes() {
        let (props, required) = schema_fields();
        let body = full();
        let given: BTreeSet<String> = body.as_object().unwrap().keys().cloned().collect();
        assert_eq!(props, given, "the schema's fields are the parser's");
        // Every field of the full request survives parsing and storing.
        let stored = split(&body).unwrap().to_json();
        let kept: BTreeSet<String> = stored.as_object().unwrap().keys().cloned().collect();
        assert_eq!(kept, given);
        // A field the schema does not name is refused by the parser.
        let mut extra = body.clone();
        extra["dataset"] = json!(1);
        assert!(
            split(&extra)
                .unwrap_err()
                .to_string()
                .contains("unknown field `dataset`")
        );
        // What the schema requires is what a job cannot go without.
        assert_eq!(
            required,
            BTreeSet::from(["dataset_id".into(), "robot".into()])
        );
        let mut no_id = body;
        no_id.as_object_mut().unwrap().remove("dataset_id");
        assert!(
            split(&no_id)
                .unwrap_err()
                .to_string()
                .contains("dataset_id")
        );
    }
}
