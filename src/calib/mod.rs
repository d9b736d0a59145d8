//! The numerical core: kinematics, error models, objectives, solvers. No web or database code.

pub mod correct;
pub mod export;
pub mod kinematics;
pub mod metrics;
pub mod objective;
pub mod params;
pub mod robots;
pub mod solve;
