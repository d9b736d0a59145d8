//! A job request: the `JobSpec` fields plus the dataset references. serde reads the body as a
//! `JobRequestBody` (whose derived schema is the OpenAPI document's `JobRequest`), and one
//! `TryFrom` checks it against the caps below and trims it into a `JobRequest`, stored
//! re-serialised (`JobRequest::to_json`), never as the raw body. The API handler takes it
//! whole; the worker reads the stored one back the same way.

use crate::calib::objective::Objective;
use crate::calib::params::Scenario;
use crate::calib::robots::{MassSpec, RobotError, short_number};
use crate::calib::solve::SolverKind;
use crate::calib::stage1::StartsFrom;
use crate::job::spec::{JobSpec, ModelChoice, RobotRef, Stage};
use serde::Deserialize;
use serde_json::{Map, Value};
use std::collections::BTreeMap;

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
    /// A payload that is not finite, negative or beyond its limits (the message names the field).
    #[error(transparent)]
    Payload(#[from] RobotError),
}

// The body of `POST /api/jobs` as serde reads it (the `JobSpec` fields plus the dataset
// references); `TryFrom` makes it a `JobRequest`. Its doc comment is the schema's description.
/// A job request: the data, the robot, and what to estimate. Keywords are read in any case.
#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(as = JobRequest, example = json!({
    "dataset_id": "0193b6f2-5c1e-7a41-9d0e-2f6c8b1a4e77", "robot": "HP20D", "model": "dh-",
    "calibrate_tool": true
}))]
pub struct JobRequestBody {
    /// The calibration data: the id (a UUID) `POST /api/datasets` returned.
    #[serde(default)]
    #[schema(value_type = uuid::Uuid, required = true)]
    dataset_id: Option<Value>,
    /// Held-out data scored after a Stage 2 fit (a dataset's UUID).
    #[serde(default)]
    #[schema(value_type = Option<uuid::Uuid>)]
    validation_dataset_id: Option<Value>,
    #[schema(value_type = RobotRef, required = true)]
    robot: Option<RobotRef>,
    /// `identify` (Stage 2, the default) or `assess` (Stage 1).
    #[serde(default, deserialize_with = "given")]
    #[schema(default = "identify")]
    stage: Option<Stage>,
    /// Parameter names to estimate (`d1`, `a2`, `theta3`, `tool_x`, `tool2_x`...); give this
    /// or `model`, not both.
    #[schema(max_items = 200)]
    params: Option<Vec<String>>,
    /// An error model (chapter 3.1), or `auto` (Stage 2: chosen by cross-validation).
    model: Option<ModelChoice>,
    /// With `model`: calibrate the tool too.
    #[serde(default, deserialize_with = "given")]
    #[schema(default = false)]
    calibrate_tool: Option<bool>,
    /// `tr` (trust region, the default) or `lm` (Levenberg-Marquardt).
    solver: Option<SolverKind>,
    /// The bounds Omega: `repaired` (the default) or `out-of-box`.
    bounds: Option<Scenario>,
    /// Half-width of Omega for the tool offsets, mm (default 10).
    #[schema(minimum = 0.0, exclusive_minimum = 0.0, maximum = 1000.0)]
    tool_bound: Option<f64>,
    /// Per-parameter half-widths of Omega, mm or degrees (at most 200 entries).
    #[schema(value_type = Option<std::collections::HashMap<String, f64>>)]
    bound_overrides: Option<BTreeMap<String, f64>>,
    /// Stage 1: the number of starts (default 50; at least 2 to measure a variance).
    #[serde(default, deserialize_with = "crate::job::integral::option")]
    #[schema(value_type = Option<u32>, minimum = 1, maximum = 1000)]
    starts: Option<usize>,
    /// Stage 1: the random seed (stored with the job, so a run can be repeated).
    #[serde(default, deserialize_with = "crate::job::integral::option")]
    seed: Option<u64>,
    /// Stage 1: the variance (unit squared) above which a parameter is flagged (default 0.1).
    #[schema(minimum = 0.0, exclusive_minimum = 0.0)]
    threshold: Option<f64>,
    /// Stage 1: where the starts come from, `sa` (simulated annealing, the default) or `uniform`.
    starts_from: Option<StartsFrom>,
    /// 3D data: `distances` (eq. 3.9, the default) or `positions`.
    objective: Option<Objective>,
    /// Stage 2: refit without the rows the outlier screen suspects.
    #[serde(default, deserialize_with = "given")]
    #[schema(default = false)]
    drop_outliers: Option<bool>,
    /// The payload behind the compliance's gravity torques, instead of the robot file's: kg
    /// (0 to 100000) and its centre of gravity `x, y, z` in mm in the tool frame.
    payload: Option<MassSpec>,
    /// 6D data: the stated noise of the positions, mm (default 0.02).
    #[schema(minimum = 0.0, exclusive_minimum = 0.0)]
    position_noise_mm: Option<f64>,
    /// 6D data: the stated noise of the orientations, degrees (default 0.01).
    #[schema(minimum = 0.0, exclusive_minimum = 0.0)]
    orientation_noise_deg: Option<f64>,
}

/// A field that may be left out but not given as null (`deserialize_with`, with
/// `#[serde(default)]`): its value, as `JobSpec` reads it.
fn given<'de, D: serde::Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> Result<Option<T>, D::Error> {
    T::deserialize(d).map(Some)
}

/// A job request, read (`JobRequestBody`), checked against the caps above and trimmed.
#[derive(Debug, Clone, Deserialize)]
#[serde(try_from = "JobRequestBody")]
pub struct JobRequest {
    /// Public ids (UUIDs), as `POST /api/datasets` returned them.
    pub dataset_id: uuid::Uuid,
    pub validation_dataset_id: Option<uuid::Uuid>,
    pub spec: JobSpec,
}

impl TryFrom<JobRequestBody> for JobRequest {
    type Error = RequestError;

    fn try_from(b: JobRequestBody) -> Result<Self, RequestError> {
        let dataset_id = match b.dataset_id {
            None | Some(Value::Null) => return Err(RequestError::NoDataset),
            Some(v) => id_field("dataset_id", &v)?,
        };
        let validation_dataset_id = match b.validation_dataset_id {
            None | Some(Value::Null) => None,
            Some(v) => Some(id_field("validation_dataset_id", &v)?),
        };
        let mut spec = JobSpec {
            robot: b.robot,
            stage: b.stage.unwrap_or_default(),
            params: b.params,
            model: b.model,
            calibrate_tool: b.calibrate_tool.unwrap_or_default(),
            solver: b.solver,
            bounds: b.bounds,
            tool_bound: b.tool_bound,
            bound_overrides: b.bound_overrides,
            starts: b.starts,
            seed: b.seed,
            threshold: b.threshold,
            starts_from: b.starts_from,
            objective: b.objective,
            drop_outliers: b.drop_outliers.unwrap_or_default(),
            payload: b.payload,
            position_noise_mm: b.position_noise_mm,
            orientation_noise_deg: b.orientation_noise_deg,
        };
        normalise(&mut spec)?;
        Ok(JobRequest {
            dataset_id,
            validation_dataset_id,
            spec,
        })
    }
}

/// serde's words for a refused request body, as the API has always given them: without the
/// reader's position, a body that is no object called that, and an unknown field answered with
/// the `JobSpec` fields (the dataset references are named by their own messages).
pub fn refusal(serde: &str) -> String {
    let mut m = serde;
    if let Some((head, tail)) = m.rsplit_once(" at line ")
        && tail
            .split_once(" column ")
            .is_some_and(|(l, c)| is_number(l) && is_number(c))
    {
        m = head;
    }
    if m.contains("expected struct JobRequestBody") {
        return RequestError::NotAnObject.to_string();
    }
    m.replace("`dataset_id`, `validation_dataset_id`, ", "")
}

fn is_number(s: &str) -> bool {
    !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit())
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
    if let Some(p) = &spec.payload {
        p.check("payload")?;
    }
    if let Some(o) = spec.bound_overrides.take() {
        if o.len() > MAX_PARAMS {
            return Err(RequestError::TooMany {
                field: "bound_overrides",
                given: o.len(),
            });
        }
        let mut trimmed = BTreeMap::new();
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

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;
    use std::collections::BTreeSet;
    use utoipa::PartialSchema;

    fn schema_fields() -> (BTreeSet<String>, BTreeSet<String>) {
        let s = serde_json::to_value(JobRequestBody::schema()).unwrap();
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

    fn read(body: &Value) -> Result<JobRequest, serde_json::Error> {
        serde_json::from_value(body.clone())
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
            "payload": {"mass_kg": 2.5, "x": 0.0, "y": 10.0, "z": 80.0},
            "position_noise_mm": 0.05, "orientation_noise_deg": 0.02,
        })
    }

    #[test]
    fn the_schema_names_every_field_the_parser_takes() {
        let (props, required) = schema_fields();
        let body = full();
        let given: BTreeSet<String> = body.as_object().unwrap().keys().cloned().collect();
        assert_eq!(props, given, "the schema's fields are the parser's");
        // Every field of the full request survives parsing and storing.
        let stored = read(&body).unwrap().to_json();
        let kept: BTreeSet<String> = stored.as_object().unwrap().keys().cloned().collect();
        assert_eq!(kept, given);
        // A field the schema does not name is refused by the parser.
        let mut extra = body.clone();
        extra["dataset"] = json!(1);
        assert!(
            read(&extra)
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
        assert!(read(&no_id).unwrap_err().to_string().contains("dataset_id"));
    }

    #[test]
    fn a_payload_is_checked_by_field() {
        let mut body = full();
        let ok = read(&body).unwrap();
        assert_eq!(ok.spec.payload.as_ref().unwrap().mass_kg, 2.5);
        assert_eq!(ok.to_json()["payload"]["z"], 80.0);
        body["payload"] = json!({ "mass_kg": -1.0 });
        let e = read(&body).unwrap_err().to_string();
        assert!(e.contains("payload mass_kg must not be negative"), "{e}");
        body["payload"] = json!({ "mass_kg": 1.0, "y": 1e9 });
        let e = read(&body).unwrap_err().to_string();
        assert!(e.contains("payload y") && e.contains("100000"), "{e}");
        body["payload"] = json!({ "mass_kg": 1.0, "colour": 1 });
        let e = read(&body).unwrap_err().to_string();
        assert!(e.contains("unknown field `colour`"), "{e}");
        body["payload"] = json!({ "x": 1.0 });
        let e = read(&body).unwrap_err().to_string();
        assert!(e.contains("mass_kg"), "{e}");
    }

    #[test]
    fn a_refused_body_keeps_the_words_the_api_gave() {
        assert_eq!(
            refusal("stage: invalid type: null, expected string or map at line 1 column 78"),
            "stage: invalid type: null, expected string or map"
        );
        assert_eq!(
            refusal("invalid type: integer `5`, expected struct JobRequestBody at line 1 column 1"),
            "the job request must be a JSON object"
        );
        let unknown = "colour: unknown field `colour`, expected one of `dataset_id`, \
                       `validation_dataset_id`, `robot`, `stage` at line 1 column 77";
        assert_eq!(
            refusal(unknown),
            "colour: unknown field `colour`, expected one of `robot`, `stage`"
        );
        assert_eq!(refusal("robot: at line one"), "robot: at line one");
    }
}
