//! Documents of the calibrated model and what is made from it: the robot file of a Stage 2
//! result, the DH table and home-pulse exports, and target corrections (mm, degrees).

use crate::calib::export::PulseExport;
use crate::calib::robots::RobotSpec;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The calibrated robot as a robot file (`calibrated_robot` of a Stage 2 result): it loads as
/// any robot does, e.g. `POST /api/robots` or `kincal calibrate --robot-file`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(transparent)]
pub struct CalibratedRobot(pub RobotSpec);

/// The `json` export: the calibrated DH table with every entry's nominal, calibrated and delta.
pub use crate::calib::export::DhTable as DhTableDoc;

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
pub use crate::calib::correct::Correction as CorrectionRow;

/// Where the whole calibrated model (geometry and pose-dependent joint errors) puts the tool
/// for each row of joint readings: `kincal predict --json` and `POST /api/jobs/{id}/predict`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct PredictionDoc {
    /// One per row of readings, in order: the tool point in the base frame (mm), and its
    /// orientation `rx, ry, rz` (degrees, `R = Rz Ry Rx`) when asked for.
    pub points: Vec<PredictionPoint>,
}

/// One predicted tool pose (mm, degrees).
pub use crate::calib::predict::PredictedPoint as PredictionPoint;
