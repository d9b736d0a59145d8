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
pub mod rigid;
pub mod robots;
pub mod solve;
pub mod stage1;
pub mod stage2;
pub mod synth;
pub mod targets;
