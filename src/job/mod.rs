//! One job from request to document, shared by `kincal calibrate`, the service's worker and its
//! HTTP handlers so all give the same answer: `spec` (what is asked), `request` (the API's body,
//! typed and normalised once), `prepare` (checked before anything is queued), `execute` (Stage 1
//! or Stage 2), `screen` (outliers), `post` (validate, export, correct a stored result) and
//! `plan` (pose planning jobs).

pub mod execute;
pub mod integral;
pub mod plan;
pub mod post;
pub mod prepare;
pub mod request;
pub mod screen;
pub mod spec;

use crate::calib::stage2::CalibError;
pub use crate::docs::build::TargetStart;
use crate::job::post::PostError;

/// Why a job was refused or stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunError {
    /// The request or data cannot be calibrated as asked (a client error).
    #[error("{0}")]
    Invalid(String),
    #[error("cancelled")]
    Cancelled,
    /// The job ran past its time limit (`--max-job-secs`) and was stopped.
    #[error("{0}")]
    TimeLimit(String),
}

impl From<CalibError> for RunError {
    fn from(e: CalibError) -> Self {
        match e {
            CalibError::Refused(m) => RunError::Invalid(m),
            CalibError::Cancelled => RunError::Cancelled,
            CalibError::TimeLimit => RunError::TimeLimit(e.to_string()),
        }
    }
}

impl From<PostError> for RunError {
    fn from(e: PostError) -> Self {
        match e {
            PostError::Invalid(m) => RunError::Invalid(m),
            PostError::Cancelled => RunError::Cancelled,
        }
    }
}

pub(crate) fn invalid(m: impl Into<String>) -> RunError {
    RunError::Invalid(m.into())
}
