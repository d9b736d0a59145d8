//! The numerical core: kinematics, error models, objectives, solvers. No web or database code.
// Index loops over small fixed dimensions read like the equations they implement.
#![allow(clippy::needless_range_loop)]

pub mod auto;
pub mod correct;
pub mod cost;
pub mod export;
pub mod identify;
pub mod kinematics;
pub mod metrics;
pub mod objective;
pub mod outliers;
pub mod params;
pub mod plan;
pub mod predict;
pub mod rigid;
pub mod robots;
pub mod solve;
pub mod stage1;
pub mod stage2;
pub mod synth;
pub mod targets;
pub mod tool_start;

pub use solve::{Control, Stop};

/// Why the core did not give a result: it refused the work as asked (a message a person can act
/// on), or it was stopped from outside (a cancel, the time limit) through its [`Control`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    #[error("{0}")]
    Refused(String),
    #[error("{0}")]
    Stopped(Stop),
}

impl From<Stop> for Error {
    fn from(s: Stop) -> Self {
        Error::Stopped(s)
    }
}

/// A refusal with `msg`.
pub(crate) fn refuse(msg: impl Into<String>) -> Error {
    Error::Refused(msg.into())
}
