//! The validation document: nominal against calibrated on held-out data (`calib::metrics`),
//! as written into a Stage 2 result and returned by `/api/jobs/{id}/validate`.

use crate::calib::metrics::iso::IsoComparison;
use crate::calib::metrics::radial::GroupDeviation;
use crate::calib::metrics::{
    Alignment, ErrorStats, Improvement1d, Improvement3d, IsoPose, IsoReport, Radial1d,
    RigidTransform, TestImprovement, TestStats, Validation1d, Validation3d,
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

    pub fn per_test(&self) -> &[TestStatsDoc] {
        match self {
            ValidationDoc::ThreeD(v) => &v.per_test,
            ValidationDoc::OneD(v) => &v.per_test,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Validation3dDoc {
    pub points: usize,
    pub nominal: AlignmentDoc,
    pub calibrated: AlignmentDoc,
    pub improvement: Improvement3dDoc,
    /// ISO 9283 over repeated poses; `null` when no pose repeats.
    #[serde(default)]
    pub iso9283: Option<IsoComparisonDoc>,
    /// Table 4.3: one entry per value of the data's `test` column.
    #[serde(default)]
    pub per_test: Vec<TestStatsDoc>,
    /// `the pose column` or `repeated joint readings (identical q1..qn)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub iso9283_poses_from: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Validation1dDoc {
    pub points: usize,
    pub nominal: Radial1dDoc,
    pub calibrated: Radial1dDoc,
    pub improvement: Improvement1dDoc,
    #[serde(default)]
    pub per_test: Vec<TestStatsDoc>,
}

/// A rigid transform `x -> R x + t` (mm); `rotation` is row-major.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct RigidTransformDoc {
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
}

/// One model's misfit after the rigid alignment fit (mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct AlignmentDoc {
    pub transform: RigidTransformDoc,
    pub axis_rms: [f64; 3],
    pub axis_rms_base: [f64; 3],
    pub rms: f64,
    pub errors: Vec<f64>,
    pub stats: ErrorStatsDoc,
}

/// Statistics of a set of errors (Table 4.3), mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct ErrorStatsDoc {
    pub count: usize,
    pub mean: f64,
    pub min: f64,
    pub max: f64,
    pub spread: f64,
    pub std_dev: f64,
    pub rms: f64,
}

/// Improvement percents, calibrated over nominal (`null` where the nominal figure is 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Improvement3dDoc {
    pub axis_rms: [Option<f64>; 3],
    pub rms: Option<f64>,
    pub mean: Option<f64>,
    pub max: Option<f64>,
    pub std_dev: Option<f64>,
    pub formula: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct IsoComparisonDoc {
    pub nominal: IsoReportDoc,
    pub calibrated: IsoReportDoc,
    pub ap_mean_improvement: Option<f64>,
    pub ap_max_improvement: Option<f64>,
    pub formula: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct IsoReportDoc {
    pub poses: Vec<IsoPoseDoc>,
    pub ap_mean: f64,
    pub ap_max: f64,
    pub rp_max: f64,
    pub ap_formula: String,
    pub rp_formula: String,
}

/// ISO 9283 figures of one repeated pose (mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct IsoPoseDoc {
    pub pose: String,
    pub repeats: usize,
    pub ap: f64,
    pub ap_xyz: [f64; 3],
    pub rp: f64,
    pub l_mean: f64,
    pub s_l: f64,
}

/// One test's rows, both models.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TestStatsDoc {
    pub test: String,
    pub points: usize,
    pub nominal: ErrorStatsDoc,
    pub calibrated: ErrorStatsDoc,
    pub improvement: TestImprovementDoc,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct TestImprovementDoc {
    pub rms: Option<f64>,
    pub mean: Option<f64>,
    pub max: Option<f64>,
    pub std_dev: Option<f64>,
    pub formula: String,
}

/// Radial validation of one model (mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Radial1dDoc {
    pub encoder: [f64; 3],
    pub residuals: Vec<f64>,
    pub rms: f64,
    pub mean: f64,
    pub mean_abs: f64,
    pub max_abs: f64,
    pub groups: Vec<GroupDeviationDoc>,
    pub deviation: Option<f64>,
    pub deviation_formula: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct GroupDeviationDoc {
    pub group: String,
    pub rows: usize,
    pub deviation: f64,
    pub measured_spread: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
pub struct Improvement1dDoc {
    pub deviation: Option<f64>,
    pub rms: Option<f64>,
    pub max_abs: Option<f64>,
    pub formula: String,
}

impl From<&ErrorStats> for ErrorStatsDoc {
    fn from(s: &ErrorStats) -> Self {
        ErrorStatsDoc {
            count: s.count,
            mean: s.mean,
            min: s.min,
            max: s.max,
            spread: s.spread,
            std_dev: s.std_dev,
            rms: s.rms,
        }
    }
}

impl From<&RigidTransform> for RigidTransformDoc {
    fn from(t: &RigidTransform) -> Self {
        RigidTransformDoc {
            rotation: t.rotation,
            translation: t.translation,
        }
    }
}

impl From<&Alignment> for AlignmentDoc {
    fn from(a: &Alignment) -> Self {
        AlignmentDoc {
            transform: (&a.transform).into(),
            axis_rms: a.axis_rms,
            axis_rms_base: a.axis_rms_base,
            rms: a.rms,
            errors: a.errors.clone(),
            stats: (&a.stats).into(),
        }
    }
}

impl From<&Improvement3d> for Improvement3dDoc {
    fn from(i: &Improvement3d) -> Self {
        Improvement3dDoc {
            axis_rms: i.axis_rms,
            rms: i.rms,
            mean: i.mean,
            max: i.max,
            std_dev: i.std_dev,
            formula: i.formula.into(),
        }
    }
}

impl From<&IsoPose> for IsoPoseDoc {
    fn from(p: &IsoPose) -> Self {
        IsoPoseDoc {
            pose: p.pose.clone(),
            repeats: p.repeats,
            ap: p.ap,
            ap_xyz: p.ap_xyz,
            rp: p.rp,
            l_mean: p.l_mean,
            s_l: p.s_l,
        }
    }
}

impl From<&IsoReport> for IsoReportDoc {
    fn from(r: &IsoReport) -> Self {
        IsoReportDoc {
            poses: r.poses.iter().map(Into::into).collect(),
            ap_mean: r.ap_mean,
            ap_max: r.ap_max,
            rp_max: r.rp_max,
            ap_formula: r.ap_formula.into(),
            rp_formula: r.rp_formula.into(),
        }
    }
}

impl From<&IsoComparison> for IsoComparisonDoc {
    fn from(c: &IsoComparison) -> Self {
        IsoComparisonDoc {
            nominal: (&c.nominal).into(),
            calibrated: (&c.calibrated).into(),
            ap_mean_improvement: c.ap_mean_improvement,
            ap_max_improvement: c.ap_max_improvement,
            formula: c.formula.into(),
        }
    }
}

impl From<&TestStats> for TestStatsDoc {
    fn from(t: &TestStats) -> Self {
        let i: &TestImprovement = &t.improvement;
        TestStatsDoc {
            test: t.test.clone(),
            points: t.points,
            nominal: (&t.nominal).into(),
            calibrated: (&t.calibrated).into(),
            improvement: TestImprovementDoc {
                rms: i.rms,
                mean: i.mean,
                max: i.max,
                std_dev: i.std_dev,
                formula: i.formula.into(),
            },
        }
    }
}

impl From<&GroupDeviation> for GroupDeviationDoc {
    fn from(g: &GroupDeviation) -> Self {
        GroupDeviationDoc {
            group: g.group.clone(),
            rows: g.rows,
            deviation: g.deviation,
            measured_spread: g.measured_spread,
        }
    }
}

impl From<&Radial1d> for Radial1dDoc {
    fn from(r: &Radial1d) -> Self {
        Radial1dDoc {
            encoder: r.encoder,
            residuals: r.residuals.clone(),
            rms: r.rms,
            mean: r.mean,
            mean_abs: r.mean_abs,
            max_abs: r.max_abs,
            groups: r.groups.iter().map(Into::into).collect(),
            deviation: r.deviation,
            deviation_formula: r.deviation_formula.into(),
        }
    }
}

impl From<&Improvement1d> for Improvement1dDoc {
    fn from(i: &Improvement1d) -> Self {
        Improvement1dDoc {
            deviation: i.deviation,
            rms: i.rms,
            max_abs: i.max_abs,
            formula: i.formula.into(),
        }
    }
}

impl Validation3dDoc {
    /// The document of a 3D validation, its per-test statistics and where its poses came from.
    pub fn new(v: &Validation3d, per_test: &[TestStats], poses_from: &str) -> Self {
        Validation3dDoc {
            points: v.points,
            nominal: (&v.nominal).into(),
            calibrated: (&v.calibrated).into(),
            improvement: (&v.improvement).into(),
            iso9283: v.iso9283.as_ref().map(Into::into),
            per_test: per_test.iter().map(Into::into).collect(),
            iso9283_poses_from: Some(poses_from.into()),
        }
    }
}

impl Validation1dDoc {
    pub fn new(v: &Validation1d, per_test: &[TestStats]) -> Self {
        Validation1dDoc {
            points: v.points,
            nominal: (&v.nominal).into(),
            calibrated: (&v.calibrated).into(),
            improvement: (&v.improvement).into(),
            per_test: per_test.iter().map(Into::into).collect(),
        }
    }
}
