//! The validation document: nominal against calibrated on held-out data, as written into a
//! Stage 2 result and returned by `/api/jobs/{id}/validate`. Its parts are `calib::metrics`'
//! own types, under the names the schema gives them.

pub use crate::calib::metrics::{
    Alignment as AlignmentDoc, ErrorStats as ErrorStatsDoc, GroupDeviation as GroupDeviationDoc,
    Improvement as ImprovementDoc, Improvement1d as Improvement1dDoc,
    IsoComparison as IsoComparisonDoc, IsoPose as IsoPoseDoc, IsoReport as IsoReportDoc,
    Radial1d as Radial1dDoc, RigidTransform as RigidTransformDoc, TestStats as TestStatsDoc,
    Validation1d as Validation1dDoc, Validation3d as Validation3dDoc,
};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// 3D (position error after a rigid alignment fit) or 1D (radial residual) validation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(tag = "kind")]
pub enum ValidationDoc {
    #[serde(rename = "3d")]
    ThreeD(Box<Validation3dDoc>),
    #[serde(rename = "1d")]
    OneD(Box<Validation1dDoc>),
}

impl ValidationDoc {
    pub fn points(&self) -> usize {
        match self {
            ValidationDoc::ThreeD(v) => v.points,
            ValidationDoc::OneD(v) => v.points,
        }
    }

    /// The calibrated model's RMS on the held-out data, mm.
    pub fn calibrated_rms(&self) -> f64 {
        match self {
            ValidationDoc::ThreeD(v) => v.calibrated.rms,
            ValidationDoc::OneD(v) => v.calibrated.rms,
        }
    }

    /// The nominal model's RMS on the held-out data, mm.
    pub fn nominal_rms(&self) -> f64 {
        match self {
            ValidationDoc::ThreeD(v) => v.nominal.rms,
            ValidationDoc::OneD(v) => v.nominal.rms,
        }
    }

    /// The calibrated model's error at each held-out point, in input order: the position
    /// error after the alignment (3D), the radial residual (1D).
    pub fn calibrated_errors(&self) -> &[f64] {
        match self {
            ValidationDoc::ThreeD(v) => &v.calibrated.errors,
            ValidationDoc::OneD(v) => &v.calibrated.residuals,
        }
    }

    pub fn per_test(&self) -> &[TestStatsDoc] {
        match self {
            ValidationDoc::ThreeD(v) => &v.per_test,
            ValidationDoc::OneD(v) => &v.per_test,
        }
    }
}
