//! One job from request to document, shared by `kincal calibrate`, the service's worker and its
//! HTTP handlers so all give the same answer: `spec` (what is asked), `request` (the API's body,
//! typed and normalised once), `prepare` (checked before anything is queued), `execute` (Stage 1
//! or Stage 2), `screen` (outliers), `post` (validate, export, correct a stored result), `predict` (the
//! tool poses of a robot file or a stored result) and `plan` (pose planning jobs).

pub mod execute;
pub mod integral;
pub mod plan;
pub mod post;
pub mod predict;
pub mod prepare;
pub mod request;
pub mod screen;
pub mod spec;

use crate::calib::{Error, Stop};
pub use crate::docs::build::TargetStart;

/// Why a job was refused or stopped: the core's [`Error`], except that a job stopped at its
/// own time limit (`--max-job-secs`) says what the limit and the job's estimated cost were.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    /// Refused as asked (a client error), or stopped by a cancel.
    #[error(transparent)]
    Calib(#[from] Error),
    /// The job ran past its time limit and was stopped.
    #[error(
        "time limit: the job ran longer than {secs} s (--max-job-secs) and was stopped; estimated cost {cost}"
    )]
    TimeLimit { secs: f64, cost: String },
}

impl From<Stop> for RunError {
    fn from(s: Stop) -> Self {
        RunError::Calib(s.into())
    }
}

pub(crate) fn invalid(m: impl Into<String>) -> RunError {
    RunError::Calib(Error::Refused(m.into()))
}
