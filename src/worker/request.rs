//! Loading a stored job for the worker: its datasets parsed and `prepare` run, the same
//! checks as at submission.

use crate::calib::robots::Robot;
use crate::dataset::Source;
use crate::run::{JobSpec, Prepared, RunError, prepare};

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
