//! A job request as stored: the `JobSpec` fields plus the dataset references.

use crate::calib::robots::Robot;
use crate::dataset::Source;
use crate::run::{JobSpec, Prepared, RunError, prepare};
use serde_json::{Map, Value};

#[derive(Debug, Clone)]
pub struct JobRequest {
    pub dataset_id: i64,
    pub validation_dataset_id: Option<i64>,
    pub spec: JobSpec,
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
    Ok(JobRequest {
        dataset_id,
        validation_dataset_id,
        spec,
    })
}

fn id_field(name: &str, v: &Value) -> Result<i64, String> {
    v.as_i64()
        .ok_or_else(|| format!("`{name}` must be a dataset id (an integer), found {v}"))
}

/// Parses the stored datasets and runs `prepare` (plus the validation set, if any): the same
/// checks at submission and in the worker.
pub fn prepare_job(
    spec: &JobSpec,
    robot: Robot,
    data: &Source,
    validation: Option<&Source>,
) -> Result<Prepared, RunError> {
    let data = data
        .parse(usize::MAX)
        .map_err(|e| RunError::Invalid(format!("dataset: {e}")))?;
    let mut prepared = prepare(spec, robot, &data)?;
    if let Some(v) = validation {
        let v = v
            .parse(usize::MAX)
            .map_err(|e| RunError::Invalid(format!("validation dataset: {e}")))?;
        prepared = prepared.with_validation(v)?;
    }
    Ok(prepared)
}
