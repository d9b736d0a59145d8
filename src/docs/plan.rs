//! The plan document: the poses chosen to measure (degrees), what the planner predicts for them
//! (mm, degrees) and what the prediction assumes; `kincal plan --json`, the body of
//! `POST /api/plans` and a plan job's result. Built by `build::plan_doc`.

use super::finite;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// One parameter's predicted standard error.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct ParamView {
    pub name: String,
    /// `mm` or `deg`.
    pub unit: String,
    pub planned: f64,
    /// `null` when no random design could be fitted.
    #[serde(with = "finite")]
    #[schema(nullable)]
    pub random: f64,
}

/// A point of the predicted-error-against-N curve.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct CurveView {
    pub points: usize,
    pub planned_mm: f64,
    #[serde(with = "finite")]
    #[schema(nullable)]
    pub random_mm: f64,
}

/// The encoder location (1D), mm, and whether the planner proposed it.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct EncoderView {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub proposed: bool,
}

/// The plan: poses (degrees), predictions (mm, degrees) and what they assume.
#[derive(Debug, Clone, Serialize, Deserialize, ToSchema)]
pub struct PlanDoc {
    pub robot: String,
    pub kind: String,
    pub model: String,
    pub objective: String,
    pub points: usize,
    /// Joint values `q1..qn` of each pose, degrees.
    pub poses: Vec<Vec<f64>>,
    /// Nominal tool point of each pose, mm.
    pub tool_points: Vec<[f64; 3]>,
    pub params: Vec<ParamView>,
    /// Predicted RMS position error of the calibrated robot over the workspace (after the best
    /// rigid alignment), mm.
    pub predicted_rms_mm: f64,
    /// The same for random poses in the same limits and box (mean over `random_designs`);
    /// `null` when no random design could be fitted.
    #[serde(with = "finite")]
    #[schema(nullable)]
    pub random_rms_mm: f64,
    pub random_designs: usize,
    pub noise_mm: f64,
    pub encoder: Option<EncoderView>,
    pub curve: Vec<CurveView>,
    pub target_mm: Option<f64>,
    pub target_reached: Option<bool>,
    pub min_points: usize,
    pub candidates: usize,
    pub seed: u64,
    /// Joint limits used, degrees.
    pub limits: Vec<[f64; 2]>,
    pub workspace: Option<[[f64; 2]; 3]>,
    /// How the prediction is made, in words.
    pub criterion: String,
    pub warnings: Vec<String>,
}

/// The plan and its poses as CSV (`q1..qn` in degrees, as `kincal plan --out` writes them):
/// the body of `POST /api/plans` and the result of a plan job.
#[derive(Debug, Serialize, Deserialize, ToSchema)]
pub struct PlanResponse {
    pub plan: PlanDoc,
    pub csv: String,
}

impl PlanResponse {
    pub fn new(plan: PlanDoc) -> Self {
        let csv = poses_csv(&plan);
        PlanResponse { plan, csv }
    }
}

/// The poses as CSV: `q1..qn` in degrees, one pose a line.
pub fn poses_csv(doc: &PlanDoc) -> String {
    let n = doc.poses.first().map_or(0, Vec::len);
    let mut out: String = (1..=n)
        .map(|j| format!("q{j}"))
        .collect::<Vec<_>>()
        .join(",");
    out.push('\n');
    for q in &doc.poses {
        let row: Vec<String> = q.iter().map(|v| format!("{v:.6}")).collect();
        out.push_str(&row.join(","));
        out.push('\n');
    }
    out
}
