//! Documents of the calibrated model and what is made from it: the robot file of a Stage 2
//! result, the DH table and home-pulse exports, and target corrections (mm, degrees).

use crate::calib::correct::Correction;
use crate::calib::export::{DhTable, PulseExport};
use crate::calib::robots::{DhRowSpec, RobotSpec, TargetSpec, ToolSpec};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The calibrated robot as a robot file (`calibrated_robot` of a Stage 2 result): it loads as
/// any robot does, e.g. `POST /api/robots` or `kincal calibrate --robot-file`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CalibratedRobot {
    pub name: String,
    pub joints: Vec<DhRowDoc>,
    #[serde(default)]
    pub tool: ToolDoc,
    /// Offsets of extra targets 2.. (mm, last link frame).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub targets: Vec<super::Xyz>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pulses_per_rev: Option<Vec<f64>>,
    /// `[min, max]` degrees per joint, the controller's (calibration keeps them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<Vec<[f64; 2]>>,
}

/// One DH row: mm and degrees; `theta` is the joint offset.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DhRowDoc {
    pub d: f64,
    pub a: f64,
    pub alpha: f64,
    #[serde(default)]
    pub theta: f64,
}

/// A tool: mm and degrees.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ToolDoc {
    #[serde(default)]
    pub x: f64,
    #[serde(default)]
    pub y: f64,
    #[serde(default)]
    pub z: f64,
    #[serde(default)]
    pub rx: f64,
    #[serde(default)]
    pub ry: f64,
    #[serde(default)]
    pub rz: f64,
}

impl From<&ToolSpec> for ToolDoc {
    fn from(t: &ToolSpec) -> Self {
        ToolDoc {
            x: t.x,
            y: t.y,
            z: t.z,
            rx: t.rx,
            ry: t.ry,
            rz: t.rz,
        }
    }
}

impl From<ToolDoc> for ToolSpec {
    fn from(t: ToolDoc) -> Self {
        ToolSpec {
            x: t.x,
            y: t.y,
            z: t.z,
            rx: t.rx,
            ry: t.ry,
            rz: t.rz,
        }
    }
}

fn xyz(t: &TargetSpec) -> super::Xyz {
    super::Xyz {
        x: t.x,
        y: t.y,
        z: t.z,
    }
}

impl From<&RobotSpec> for CalibratedRobot {
    fn from(s: &RobotSpec) -> Self {
        CalibratedRobot {
            name: s.name.clone(),
            joints: s
                .joints
                .iter()
                .map(|j| DhRowDoc {
                    d: j.d,
                    a: j.a,
                    alpha: j.alpha,
                    theta: j.theta,
                })
                .collect(),
            tool: (&s.tool).into(),
            targets: s.targets.iter().map(xyz).collect(),
            pulses_per_rev: s.pulses_per_rev.clone(),
            limits: s.limits.clone(),
        }
    }
}

impl CalibratedRobot {
    /// The robot file, to load with `RobotSpec::to_robot`.
    pub fn to_spec(&self) -> RobotSpec {
        RobotSpec {
            name: self.name.clone(),
            joints: self
                .joints
                .iter()
                .map(|j| DhRowSpec {
                    d: j.d,
                    a: j.a,
                    alpha: j.alpha,
                    theta: j.theta,
                })
                .collect(),
            tool: self.tool.into(),
            targets: self
                .targets
                .iter()
                .map(|t| TargetSpec {
                    x: t.x,
                    y: t.y,
                    z: t.z,
                })
                .collect(),
            pulses_per_rev: self.pulses_per_rev.clone(),
            limits: self.limits.clone(),
        }
    }
}

/// The `json` export: the calibrated DH table with every entry's nominal, calibrated and delta.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DhTableDoc {
    pub robot: String,
    pub joints: Vec<DhTableRowDoc>,
    pub tool: ToolDoc,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub targets: Vec<super::Xyz>,
    pub parameters: Vec<ParamRowDoc>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct DhTableRowDoc {
    pub joint: usize,
    pub d: f64,
    pub a: f64,
    pub alpha: f64,
    pub theta: f64,
    pub delta_d: f64,
    pub delta_a: f64,
    pub delta_alpha: f64,
    pub delta_theta: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ParamRowDoc {
    pub parameter: String,
    /// `mm` or `deg`.
    pub unit: String,
    pub nominal: f64,
    pub calibrated: f64,
    pub delta: f64,
}

impl From<&DhTable> for DhTableDoc {
    fn from(t: &DhTable) -> Self {
        DhTableDoc {
            robot: t.robot.clone(),
            joints: t
                .joints
                .iter()
                .map(|r| DhTableRowDoc {
                    joint: r.joint,
                    d: r.d,
                    a: r.a,
                    alpha: r.alpha,
                    theta: r.theta,
                    delta_d: r.delta_d,
                    delta_a: r.delta_a,
                    delta_alpha: r.delta_alpha,
                    delta_theta: r.delta_theta,
                })
                .collect(),
            tool: (&t.tool).into(),
            targets: t.targets.iter().map(xyz).collect(),
            parameters: t
                .parameters
                .iter()
                .map(|p| ParamRowDoc {
                    parameter: p.parameter.clone(),
                    unit: p.unit.clone(),
                    nominal: p.nominal,
                    calibrated: p.calibrated,
                    delta: p.delta,
                })
                .collect(),
        }
    }
}

/// The `pulses` export: home-position corrections of every axis and their convention.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PulsesDoc {
    pub axes: Vec<PulseAxisDoc>,
    pub convention: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PulseAxisDoc {
    pub axis: usize,
    pub delta_theta_deg: f64,
    pub pulses_per_rev: f64,
    pub pulses: i64,
    /// `delta_theta_deg` minus what `pulses` carries (at most half a pulse).
    pub residual_deg: f64,
}

impl From<&PulseExport> for PulsesDoc {
    fn from(p: &PulseExport) -> Self {
        PulsesDoc {
            axes: p
                .axes
                .iter()
                .map(|a| PulseAxisDoc {
                    axis: a.axis,
                    delta_theta_deg: a.delta_theta_deg,
                    pulses_per_rev: a.pulses_per_rev,
                    pulses: a.pulses,
                    residual_deg: a.residual_deg,
                })
                .collect(),
            convention: p.convention.into(),
        }
    }
}

/// Joint values to command to the nominal controller so the real robot reaches each target.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CorrectionDoc {
    pub robot: String,
    pub corrections: Vec<CorrectionRow>,
}

/// One target's correction (degrees, mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct CorrectionRow {
    /// Joint values to command to the nominal controller.
    pub q_deg: Vec<f64>,
    /// The nominal controller's joints for the same target.
    pub nominal_q_deg: Vec<f64>,
    /// `|f_cal(q) - target|`.
    pub position_error_mm: f64,
    /// When an orientation was asked for: the angle left between it and the calibrated pose.
    pub orientation_error_deg: Option<f64>,
    pub iterations: usize,
    pub converged: bool,
    /// Where the nominal controller thinks `q_deg` goes: the Cartesian target to send instead.
    pub nominal_position: [f64; 3],
    pub nominal_rpy_deg: [f64; 3],
}

impl From<&Correction> for CorrectionRow {
    fn from(c: &Correction) -> Self {
        CorrectionRow {
            q_deg: c.q_deg.clone(),
            nominal_q_deg: c.nominal_q_deg.clone(),
            position_error_mm: c.position_error_mm,
            orientation_error_deg: c.orientation_error_deg,
            iterations: c.iterations,
            converged: c.converged,
            nominal_position: c.nominal_position,
            nominal_rpy_deg: c.nominal_rpy_deg,
        }
    }
}
