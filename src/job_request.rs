//! A job request: the `JobSpec` fields plus the dataset references, parsed, checked against the
//! caps below and trimmed, then stored re-serialised (`JobRequest::to_json`), never as the raw
//! body. The API handler takes it whole; the worker reads the stored one back the same way.

use crate::calib::robots::short_number;
use crate::run::{JobSpec, RobotRef};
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
pub fn split(body: &Value) -> Result<JobRequest, String> {
    let Value::Object(obj) = body else {
        return Err("the job request must be a JSON object".into());
    };
    let mut rest: Map<String, Value> = obj.clone();
    let dataset_id = match rest.remove("dataset_id") {
        None | Some(Value::Null) => {
            return Err("missing field `dataset_id` (the id POST /api/datasets returned)".into());
        }
        Some(v) => id_field("dataset_id", &v)?,
    };
    let validation_dataset_id = match rest.remove("validation_dataset_id") {
        None | Some(Value::Null) => None,
        Some(v) => Some(id_field("validation_dataset_id", &v)?),
    };
    let spec: JobSpec = serde_path_to_error::deserialize(Value::Object(rest)).map_err(|e| {
        let path = e.path().to_string();
        if path == "." {
            e.into_inner().to_string()
        } else {
            format!("{path}: {}", e.into_inner())
        }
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
fn normalise(spec: &mut JobSpec) -> Result<(), String> {
    match &mut spec.robot {
        Some(RobotRef::Name(n)) => trim_field("robot", n)?,
        Some(RobotRef::Spec(r)) => trim_field("robot.name", &mut r.name)?,
        None => {}
    }
    if let Some(p) = &mut spec.params {
        if p.len() > MAX_PARAMS {
            return Err(format!(
                "params: {} entries, more than the limit of {MAX_PARAMS}",
                p.len()
            ));
        }
        for (i, name) in p.iter_mut().enumerate() {
            trim_field(&format!("params[{i}]"), name)?;
        }
    }
    if let Some(t) = spec.tool_bound
        && t.is_finite()
        && t > MAX_TOOL_BOUND_MM
    {
        return Err(format!(
            "tool_bound: {} mm is beyond the limit of {MAX_TOOL_BOUND_MM} mm",
            short_number(t)
        ));
    }
    if let Some(o) = spec.bound_overrides.take() {
        if o.len() > MAX_PARAMS {
            return Err(format!(
                "bound_overrides: {} entries, more than the limit of {MAX_PARAMS}",
                o.len()
            ));
        }
        let mut trimmed = std::collections::BTreeMap::new();
        for (mut name, v) in o {
            trim_field("bound_overrides", &mut name)?;
            if v.is_finite() && v.abs() > MAX_BOUND {
                return Err(format!(
                    "bound_overrides.{name}: {} is beyond the limit of {MAX_BOUND} (mm, or degrees for an angle)",
                    short_number(v)
                ));
            }
            trimmed.insert(name, v);
        }
        spec.bound_overrides = Some(trimmed);
    }
    Ok(())
}

/// Trims `v` in place; at most `MAX_NAME_CHARS` characters may remain.
fn trim_field(field: &str, v: &mut String) -> Result<(), String> {
    let t = v.trim();
    let n = t.chars().count();
    if n > MAX_NAME_CHARS {
        return Err(format!(
            "{field}: {n} characters, more than the limit of {MAX_NAME_CHARS}"
        ));
    }
    if t.len() != v.len() {
        *v = t.to_owned();
    }
    Ok(())
}

fn id_field(name: &str, v: &Value) -> Result<uuid::Uuid, String> {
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
        .ok_or_else(|| {
            format!(
                "`{name}` must be a dataset id (the UUID string POST /api/datasets returned), found {}",
                shown()
            )
        })
}
