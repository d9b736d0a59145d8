//! TEMPORARY stand-in for the lead's `src/run.rs` (same signatures); deleted at the merge.

use crate::calib::robots::{Robot, RobotSpec};
use crate::dataset::Dataset;
use serde::Deserialize;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    pub robot: RobotRef,
    #[serde(default)]
    pub stage: Stage,
    pub params: Option<Vec<String>>,
    pub model: Option<String>,
    #[serde(default)]
    pub calibrate_tool: bool,
    pub solver: Option<String>,
    pub bounds: Option<String>,
    pub tool_bound: Option<f64>,
    pub starts: Option<usize>,
    pub seed: Option<u64>,
    pub threshold: Option<f64>,
    pub starts_from: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
pub enum RobotRef {
    Name(String),
    Spec(RobotSpec),
}

#[derive(Debug, Clone, Copy, Default, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Stage {
    #[default]
    Identify,
    Assess,
}

#[derive(Debug, Clone)]
pub struct Prepared {
    stage: Stage,
    steps: usize,
    points: usize,
}

pub struct Progress<'a> {
    pub cancel: Option<&'a AtomicBool>,
    pub on_progress: Option<&'a (dyn Fn(f64) + Sync)>,
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("{0}")]
    Invalid(String),
    #[error("cancelled")]
    Cancelled,
}

pub fn prepare(spec: &JobSpec, robot: Robot, data: &Dataset) -> Result<Prepared, RunError> {
    if let Some(p) = &spec.params {
        for name in p {
            if crate::calib::kinematics::ParamKind::parse(name, robot.joints()).is_none() {
                return Err(RunError::Invalid(format!("unknown parameter '{name}'")));
            }
        }
    }
    if data.points() < 22 {
        return Err(RunError::Invalid(format!(
            "too few points: {} rows for 11 parameters",
            data.points()
        )));
    }
    Ok(Prepared {
        stage: spec.stage,
        steps: spec.starts.unwrap_or(4) * 5,
        points: data.points(),
    })
}

pub fn execute(job: &Prepared, progress: Progress<'_>) -> Result<serde_json::Value, RunError> {
    for i in 0..job.steps {
        if progress.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            return Err(RunError::Cancelled);
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
        if let Some(f) = progress.on_progress {
            f((i + 1) as f64 / job.steps as f64);
        }
    }
    Ok(serde_json::json!({"stage": format!("{:?}", job.stage), "points": job.points}))
}
