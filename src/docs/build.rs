//! Building the documents (`crate::docs`) from the core's results: Stage 2, Stage 1 and the
//! pose plan. Units: mm and degrees.

use crate::calib::auto::AutoChoice;
use crate::calib::identify::{Identifiability, strong_pairs};
use crate::calib::kinematics::{Geometry, ParamKind};
use crate::calib::objective::{FRAME_NAMES, Objective};
use crate::calib::params::{BoundSettings, Method, ModelKind, Selection};
use crate::calib::plan::{PlanResult, PlanSpec};
use crate::calib::robots::Robot;
use crate::calib::solve::SolverKind;
use crate::calib::stage1::{AssessResult, AssessSpec};
use crate::calib::stage2::Stage2Result;
use crate::docs::plan::{CurveView, EncoderView, ParamView, PlanDoc};
use crate::docs::{
    Agreement, AutoCandidate, AutoDoc, BelowPointsRule, Correlated, EncoderDoc, Estimate, FrameDoc,
    FrameValue, IdentifiabilityDoc, Spread, Stage1Doc, Stage1Solution, Stage2Doc, TargetDoc,
    WidenedBound, Xyz,
};

fn unit(k: ParamKind) -> &'static str {
    k.unit()
}

fn user(k: ParamKind, v: f64) -> f64 {
    k.to_user(v)
}

/// One target of the data: its label and its starting offset (mm in the last link frame).
#[derive(Debug, Clone, PartialEq)]
pub struct TargetStart {
    pub label: String,
    pub offset: [f64; 3],
    /// `robot`: the robot file's tool or `targets`; `data`: placed from the data
    /// (`calib::targets::starting_offsets`).
    pub from: &'static str,
}

/// What a document says about the job besides the core's result (`run::Prepared` gives it).
#[derive(Debug, Clone, Copy)]
pub struct JobContext<'a> {
    pub robot: &'a Robot,
    pub model: Option<ModelKind>,
    pub calibrate_tool: bool,
    pub solver: SolverKind,
    pub bounds: &'a BoundSettings,
    /// Rows of the calibration data.
    pub points: usize,
    pub method: Method,
    pub selection: &'a Selection,
    pub targets: &'a [TargetStart],
    pub assess: &'a AssessSpec,
}

/// The Stage 2 document (`kincal calibrate --json`), before the outlier screen, validation and
/// warnings are added.
pub fn stage2_doc(job: &JobContext<'_>, r: &Stage2Result) -> Stage2Doc {
    let count = r.residual_count.max(1) as f64;
    Stage2Doc {
        method: r.method.as_str().into(),
        robot: job.robot.name.clone(),
        model: job.model.map(|m| m.as_str().into()),
        calibrate_tool: job.calibrate_tool,
        solver: job.solver.as_str().into(),
        bounds: job.bounds.scenario.as_str().into(),
        objective: r.objective.as_str().into(),
        points: job.points,
        residuals: r.residual_count,
        parameters: estimates(r),
        rms_before_mm: r.rms_before,
        rms_after_mm: r.rms_after,
        max_before_mm: r.max_before,
        max_after_mm: r.max_after,
        sigma_mm: r.sigma,
        iterations: r.report.iterations,
        evaluations: r.report.evaluations,
        termination: r.report.termination.as_str().into(),
        converged: r.report.termination.converged(),
        cost_history: r
            .report
            .cost_history
            .iter()
            .map(|c| 2.0 * c / count)
            .collect(),
        correlation: r.correlation.clone(),
        correlated: strong_pairs(job.selection.len().min(r.correlation.len()), |a, b| {
            r.correlation[a][b]
        })
        .into_iter()
        .map(|(a, b, rho)| Correlated {
            a: var_name(job, a),
            b: var_name(job, b),
            rho,
        })
        .collect(),
        calibrated_robot: crate::job::post::calibrated_robot(job.robot, &r.calibrated),
        point_residuals_before_mm: r.point_residuals_before.clone(),
        point_residuals_after_mm: r.point_residuals_after.clone(),
        elapsed_ms: r.elapsed_ms,
        targets: targets_doc(job.targets, Some(&r.calibrated)),
        frame: frame_doc(r),
        encoder: r.encoder.as_ref().map(|(e, s, at_bound)| EncoderDoc {
            x: e.x,
            y: e.y,
            z: e.z,
            std_error: [s.x, s.y, s.z],
            at_bound: *at_bound,
        }),
        validation: None,
        outlier_screen: None,
        outliers: Vec::new(),
        dropped_lines: Vec::new(),
        drop_outliers: false,
        auto: None,
        warnings: Vec::new(),
        orientation_fit: r.orientation.map(|(o, rows)| super::OrientationFit {
            rows,
            rms_before_deg: o[0].to_degrees(),
            max_before_deg: o[1].to_degrees(),
            rms_after_deg: o[2].to_degrees(),
            max_after_deg: o[3].to_degrees(),
        }),
    }
}

/// The estimates in their units (mm, degrees).
fn estimates(r: &Stage2Result) -> Vec<Estimate> {
    r.estimates
        .iter()
        .map(|e| {
            let k = e.kind;
            Estimate {
                name: k.name(),
                unit: unit(k).into(),
                nominal: user(k, e.nominal),
                estimate: user(k, e.nominal + e.delta),
                delta: user(k, e.delta),
                std_error: user(k, e.std_error),
                at_bound: e.at_bound,
            }
        })
        .collect()
}

/// The measuring device's frame (positions objective), mm and degrees.
fn frame_doc(r: &Stage2Result) -> Option<FrameDoc> {
    let (v, se) = r.frame.as_ref()?;
    let shown = |k: usize, x: f64| if k < 3 { x } else { x.to_degrees() };
    Some(FrameDoc {
        note: "the measuring device's frame in the robot base frame: base point = R m + t, R = Rz(rz) Ry(ry) Rx(rx); mm and degrees".into(),
        values: FRAME_NAMES
            .iter()
            .enumerate()
            .map(|(k, n)| FrameValue {
                name: n.to_string(),
                unit: if k < 3 { "mm" } else { "deg" }.into(),
                value: shown(k, v[k]),
                std_error: shown(k, se[k]),
            })
            .collect(),
    })
}

/// The data's targets: label, parameter names, the starting offset and where it came from, and
/// the calibrated offset (Stage 2).
pub fn targets_doc(targets: &[TargetStart], calibrated: Option<&Geometry>) -> Vec<TargetDoc> {
    let xyz = |v: [f64; 3]| Xyz {
        x: v[0],
        y: v[1],
        z: v[2],
    };
    targets
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let parameters: Vec<String> = if k == 0 {
                vec!["tool_x".into(), "tool_y".into(), "tool_z".into()]
            } else {
                (0..3).map(|a| ParamKind::Target(k, a).name()).collect()
            };
            TargetDoc {
                target: t.label.clone(),
                parameters,
                start: xyz(t.offset),
                start_from: match t.from {
                    "data" => "placed from the data through the nominal model (the robot file gives no offset for it)",
                    _ if k == 0 => "the robot file's tool",
                    _ => "the robot file's targets",
                }
                .into(),
                calibrated: calibrated.filter(|g| k < g.targets()).map(|g| {
                    let o = g.target_offset(k);
                    xyz([o.x, o.y, o.z])
                }),
            }
        })
        .collect()
}

fn var_name(job: &JobContext<'_>, k: usize) -> String {
    match job.selection.kinds.get(k) {
        Some(kind) => kind.name(),
        None if job.method == Method::OneD => {
            ["encoder_x", "encoder_y", "encoder_z"][k - job.selection.len()].to_string()
        }
        None => FRAME_NAMES[k - job.selection.len()].to_string(),
    }
}

/// What `model: auto` tried and why it chose what it chose.
pub fn auto_doc(c: &AutoChoice) -> AutoDoc {
    let chosen = &c.candidates[c.chosen];
    AutoDoc {
        chosen: chosen.name.clone(),
        parameters: chosen.selection.names(),
        reason: c.reason.clone(),
        folds: c.folds,
        poses: c.poses,
        cv_rms_mm: c.cv_rms,
        rule: format!(
            "{}-fold cross-validation over poses (repeated readings kept together); the smallest candidate within {:.0}% of the best held-out RMS wins, and none that predicts worse than the nominal robot; a bound that holds a parameter is doubled (at most {} times) while cross-validation improves by more than {:.0}%",
            c.folds,
            crate::calib::auto::PARSIMONY * 100.0,
            crate::calib::auto::WIDEN_STEPS,
            crate::calib::auto::PARSIMONY * 100.0
        ),
        candidates: c
            .candidates
            .iter()
            .map(|k| AutoCandidate {
                name: k.name.clone(),
                parameters: k.selection.names(),
                unknowns: k.unknowns,
                cv_rms_mm: k.cv_rms,
                fold_rms_mm: k.fold_rms.clone(),
                note: k.note.clone(),
            })
            .collect(),
        widened_bounds: c
            .widened
            .iter()
            .map(|w| WidenedBound {
                name: w.kind.name(),
                unit: unit(w.kind).into(),
                from: w.from,
                to: w.to,
            })
            .collect(),
        below_points_rule: c.below_rule.map(|(unknowns, needed)| BelowPointsRule {
            unknowns,
            poses: c.poses,
            poses_the_rule_needs: needed,
            short_by: needed.saturating_sub(c.poses),
            note: "fewer poses than twice the unknowns (§4.3): accepted because the set has full rank in every fold and cross-validation supports it".into(),
        }),
    }
}

fn identifiability_doc(job: &JobContext<'_>, id: &Identifiability) -> IdentifiabilityDoc {
    let names = |v: &[usize]| v.iter().map(|&k| var_name(job, k)).collect::<Vec<_>>();
    IdentifiabilityDoc {
        rank: id.rank,
        condition_number: id.condition_number,
        singular_values: id.singular_values.clone(),
        unidentifiable: names(&id.unidentifiable),
        dependent_groups: id.dependent_groups.iter().map(|g| names(g)).collect(),
        recommended: names(&id.recommended),
        correlated: id
            .correlated
            .iter()
            .map(|&(a, b, rho)| Correlated {
                a: var_name(job, a),
                b: var_name(job, b),
                rho,
            })
            .collect(),
    }
}

/// Where the variance test and the Jacobian agree: both should name the same suspects.
fn agreement(job: &JobContext<'_>, r: &AssessResult) -> Agreement {
    let id = &r.at_nominal;
    let mut suspects: Vec<usize> = id.unidentifiable.clone();
    for g in &id.dependent_groups {
        suspects.extend(g.iter().copied());
    }
    let flagged: Vec<usize> = (0..r.params.len())
        .filter(|&k| r.params[k].flagged)
        .collect();
    let only_variance: Vec<String> = flagged
        .iter()
        .filter(|k| !suspects.contains(k))
        .map(|&k| var_name(job, k))
        .collect();
    let only_jacobian: Vec<String> = suspects
        .iter()
        .filter(|&&k| k < r.params.len() && !flagged.contains(&k))
        .map(|&k| var_name(job, k))
        .collect();
    let groups_flagged = id
        .dependent_groups
        .iter()
        .all(|g| g.iter().any(|k| flagged.contains(k)));
    Agreement {
        agrees: only_variance.is_empty() && groups_flagged,
        flagged_not_in_jacobian: only_variance,
        in_dependency_not_flagged: only_jacobian,
        note: "a parameter can sit in a dependency yet vary little when its lever arm is short (e.g. tool_x with theta6)".into(),
    }
}

/// The Stage 1 document (`kincal calibrate --stage assess --json`).
pub fn stage1_doc(job: &JobContext<'_>, r: &AssessResult) -> Stage1Doc {
    let n = r.solutions.len().max(1) as f64;
    Stage1Doc {
        method: r.method.as_str().into(),
        objective: r.objective.as_str().into(),
        robot: job.robot.name.clone(),
        starts: r.solutions.len(),
        starts_from: job.assess.starts_from.as_str().into(),
        seed: job.assess.seed,
        threshold: job.assess.threshold,
        parameters: r
            .params
            .iter()
            .map(|p| Spread {
                name: p.kind.name(),
                unit: unit(p.kind).into(),
                nominal: p.nominal,
                mean: p.mean,
                variance: p.variance,
                min: p.min,
                max: p.max,
                flagged: p.flagged,
            })
            .collect(),
        flagged: r
            .params
            .iter()
            .filter(|p| p.flagged)
            .map(|p| p.kind.name())
            .collect(),
        solutions: r
            .solutions
            .iter()
            .map(|s| Stage1Solution {
                cost: s.objective,
                start_cost: s.start_objective,
                iterations: s.iterations,
                evaluations: s.evaluations,
            })
            .collect(),
        mean_tr_iterations: r.solutions.iter().map(|s| s.iterations as f64).sum::<f64>() / n,
        identifiability: identifiability_doc(job, &r.at_nominal),
        identifiability_at_solution: identifiability_doc(job, &r.at_solution),
        agreement: agreement(job, r),
        elapsed_ms: r.elapsed_ms,
        warnings: Vec::new(),
    }
}

/// What a plan document says besides the planner's result (`job::plan::PreparedPlan` gives it).
#[derive(Debug, Clone, Copy)]
pub struct PlanContext<'a> {
    pub robot: &'a Robot,
    pub spec: &'a PlanSpec,
    /// The model as planned, e.g. `dh-`, `params` or `auto (planned for dh- with the tool)`.
    pub model: &'a str,
    pub target_mm: Option<f64>,
    pub warnings: &'a [String],
}

fn criterion_text(spec: &PlanSpec) -> String {
    let model = match (spec.method, spec.objective) {
        (Method::OneD, _) => "sigma^2 H^-1 of the radial fit (encoder estimated)",
        (Method::ThreeD, Objective::Positions) => {
            "sigma^2 H^-1 of the positions fit (device frame estimated)"
        }
        (Method::ThreeD, Objective::Distances) => {
            "the pair-distance fit's sandwich sigma^2 H^-1 (J^T B)(J^T B)^T H^-1 (poses chosen by the positions information)"
        }
    };
    format!(
        "I-optimal: mean squared position error over {} validation poses in the same limits and box, after the best rigid alignment, from {model}, linearised at the nominal robot",
        crate::calib::plan::VALIDATION_POSES
    )
}

/// The plan document (`kincal plan --json`) of the planner's result.
pub fn plan_doc(p: &PlanContext<'_>, r: &PlanResult) -> PlanDoc {
    let robot = p.robot;
    let n = robot.joints();
    let mut warnings = p.warnings.to_vec();
    if r.target_reached == Some(false) {
        warnings.push(format!(
            "the target is not reached within {} poses: the plan holds the most poses tried",
            r.points
        ));
    }
    PlanDoc {
        robot: robot.name.clone(),
        kind: p.spec.method.as_str().to_string(),
        model: p.model.into(),
        objective: p.spec.objective.as_str().to_string(),
        points: r.points,
        poses: r
            .q
            .chunks_exact(n)
            .map(|c| c.iter().map(|v| v.to_degrees()).collect())
            .collect(),
        tool_points: r.tool_points.iter().map(|t| [t.x, t.y, t.z]).collect(),
        params: r
            .params
            .iter()
            .map(|x| ParamView {
                name: x.name.clone(),
                unit: x.unit.to_string(),
                planned: x.planned,
                random: x.random,
            })
            .collect(),
        predicted_rms_mm: r.predicted_rms_mm,
        random_rms_mm: r.random_rms_mm,
        random_designs: r.random_designs,
        noise_mm: p.spec.noise_mm,
        encoder: r.encoder.map(|e| EncoderView {
            x: e.x,
            y: e.y,
            z: e.z,
            proposed: r.encoder_proposed,
        }),
        curve: r
            .curve
            .iter()
            .map(|c| CurveView {
                points: c.points,
                planned_mm: c.planned_mm,
                random_mm: c.random_mm,
            })
            .collect(),
        target_mm: p.target_mm,
        target_reached: r.target_reached,
        min_points: r.min_points,
        candidates: r.candidates,
        seed: p.spec.seed,
        limits: p
            .spec
            .limits
            .iter()
            .map(|l| l.map(|v| (v.to_degrees() * 1e9).round() / 1e9))
            .collect(),
        workspace: p.spec.workspace,
        criterion: criterion_text(p.spec),
        warnings,
    }
}
