//! Stage 1 (§3.5): SA-TR global search as an automated relevance assessment.
//!
//! K annealing runs (default 50) from random points of Omega propose starting points; the Stage 2
//! trust region polishes each. A parameter whose estimates vary across the K solutions while the
//! objective does not is redundant or irrelevant (Table 3.6): it is flagged when its variance (in
//! its own unit squared, mm^2 or deg^2) exceeds the threshold. The default threshold, 0.1, sits
//! well between Table 3.6's identifiable 0.000-0.006 and its redundant 1.184-2.263.
//! `StartsFrom::Uniform` skips the annealing (the comparison of §4.3).
//!
//! Starts run in parallel (rayon), each on its own single-threaded problem with its own
//! ChaCha stream, and results are kept in start order, so they do not depend on the thread count.
//! A start's problem is a clone of one base problem that shares the read-only data (the
//! measurements and the measured-distance cache, behind `Arc`s): each start owns only its
//! scratch (tool points, their Jacobian, the last normal equations), so the memory of a run
//! does not grow with the data times the starts running at once.

use super::identify::Identifiability;
use super::kinematics::ParamKind;
use super::objective::{Measurements, Objective, Problem};
use super::params::{BoundSettings, Method, Selection};
use super::robots::Robot;
use super::solve::anneal::{SaSettings, anneal, uniform_point};
use super::solve::{Control, Settings, Stop, tr};
use super::stage2::{self, CalibError};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

/// Where the trust region's starting points come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StartsFrom {
    Sa,
    Uniform,
}

impl StartsFrom {
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "sa" => Some(StartsFrom::Sa),
            "uniform" => Some(StartsFrom::Uniform),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            StartsFrom::Sa => "sa",
            StartsFrom::Uniform => "uniform",
        }
    }
}

/// Default variance threshold (unit^2) above which a parameter is flagged.
pub const DEFAULT_THRESHOLD: f64 = 0.1;

/// Settings of an assessment.
#[derive(Debug, Clone, PartialEq)]
pub struct AssessSpec {
    pub starts: usize,
    pub seed: u64,
    pub threshold: f64,
    pub starts_from: StartsFrom,
    pub sa: SaSettings,
    pub tr_iterations: usize,
    /// 3D data: pair distances, or positions with the device frame (the annealing then
    /// compares each proposal's points after their best rigid fit; the trust region estimates
    /// the frame with the errors).
    pub objective: Objective,
}

/// Stage 1 on 3D data fits distances while the pairs are few, positions beyond.
pub const STAGE1_POSITIONS_ABOVE_PAIRS: usize = 20_000;

/// The objective Stage 1 uses when none is asked for.
pub fn default_objective(meas: &Measurements) -> Objective {
    if meas.method() == Method::ThreeD && meas.residual_count() > STAGE1_POSITIONS_ABOVE_PAIRS {
        Objective::Positions
    } else {
        Objective::Distances
    }
}

impl Default for AssessSpec {
    fn default() -> Self {
        AssessSpec {
            starts: 50,
            seed: 1,
            threshold: DEFAULT_THRESHOLD,
            starts_from: StartsFrom::Sa,
            sa: SaSettings::default(),
            tr_iterations: 100,
            objective: Objective::Distances,
        }
    }
}

/// Hooks: cancel flag and progress `(starts done, starts)`.
#[derive(Default, Clone, Copy)]
pub struct AssessControl<'a> {
    pub cancel: Option<&'a AtomicBool>,
    pub progress: Option<&'a (dyn Fn(usize, usize) + Sync)>,
}

/// Spread of one parameter across the solutions, in user units (mm or degrees).
#[derive(Debug, Clone, PartialEq)]
pub struct ParamSpread {
    pub kind: ParamKind,
    pub nominal: f64,
    pub mean: f64,
    pub variance: f64,
    pub min: f64,
    pub max: f64,
    pub flagged: bool,
}

/// One polished start.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// Eq. (3.9) or (3.11): mean squared residual, mm^2.
    pub objective: f64,
    pub start_objective: f64,
    pub iterations: usize,
    pub evaluations: usize,
}

/// The assessment.
#[derive(Debug, Clone)]
pub struct AssessResult {
    pub method: Method,
    pub objective: Objective,
    pub params: Vec<ParamSpread>,
    pub solutions: Vec<Solution>,
    pub at_nominal: Identifiability,
    pub at_solution: Identifiability,
    pub cancelled: bool,
    pub elapsed_ms: f64,
}

/// Stage 1 accepts parameters Stage 2 refuses; it only needs matching joints and enough points.
pub fn check(
    robot: &Robot,
    meas: &Measurements,
    selection: &Selection,
    spec: &AssessSpec,
) -> Result<(), CalibError> {
    stage2::check_points(robot, meas, selection)?;
    if spec.starts < 2 {
        return Err(CalibError::Refused(
            "Stage 1 needs at least 2 starts to measure a variance".into(),
        ));
    }
    Ok(())
}

/// Runs the SA-TR global search and the Jacobian analysis.
pub fn assess(
    robot: &Robot,
    meas: &Measurements,
    selection: &Selection,
    bounds: &BoundSettings,
    spec: &AssessSpec,
    control: AssessControl<'_>,
) -> Result<AssessResult, CalibError> {
    assess_until(robot, meas, selection, bounds, spec, control, None)
}

/// `assess` with a deadline: past it every start stops and the result is
/// `CalibError::TimeLimit` (a cancel still gives a result with `cancelled` set).
pub fn assess_until(
    robot: &Robot,
    meas: &Measurements,
    selection: &Selection,
    bounds: &BoundSettings,
    spec: &AssessSpec,
    control: AssessControl<'_>,
    deadline: Option<Instant>,
) -> Result<AssessResult, CalibError> {
    Control::new(control.cancel, deadline)
        .watch(|ctl| assess_watched(robot, meas, selection, bounds, spec, control, ctl))
}

/// `assess_until` under a watch: `ctl` carries the interrupt every start's problem reads.
fn assess_watched(
    robot: &Robot,
    meas: &Measurements,
    selection: &Selection,
    bounds: &BoundSettings,
    spec: &AssessSpec,
    control: AssessControl<'_>,
    ctl: Control<'_>,
) -> Result<AssessResult, CalibError> {
    let start = Instant::now();
    check(robot, meas, selection, spec)?;
    let method = meas.method();
    let m = selection.len();
    let encoder = match method {
        Method::OneD => {
            let (c, r) = stage2::locate_encoder(robot, meas)?;
            Some((c, r + base_motion_reach(selection, bounds, c.xy().norm())))
        }
        Method::ThreeD => None,
    };
    let base = Problem::new(robot.geometry(), selection.indices.clone(), meas.clone())
        .single_threaded()
        .with_objective(spec.objective)
        .with_interrupt(ctl.interrupt());
    let vb = stage2::problem_bounds(&base, selection, bounds, encoder);
    let positions = base.objective() == Objective::Positions;
    // The annealing searches the errors only; the frame follows by a rigid fit.
    let mut vb_search = vb.clone();
    if positions {
        for k in m..vb.lower.len() {
            vb_search.lower[k] = 0.0;
            vb_search.upper[k] = 0.0;
        }
    }
    let done = AtomicUsize::new(0);
    let run = |k: usize| -> Option<(Vec<f64>, Solution)> {
        if ctl.cancelled() {
            return None;
        }
        // Shares `base`'s measurements and distance cache; only the scratch is copied.
        let mut problem = base.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
        rng.set_stream(k as u64);
        problem.set_profile_frame(positions);
        let x0 = match spec.starts_from {
            StartsFrom::Sa => anneal(&mut problem, &vb_search, &spec.sa, &mut rng, ctl).0,
            StartsFrom::Uniform => uniform_point(&vb_search, &mut rng),
        };
        problem.set_profile_frame(false);
        let x0 = if positions { problem.reframe(&x0) } else { x0 };
        if ctl.cancelled() {
            return None;
        }
        let start_cost = problem.cost(&x0);
        let settings = Settings::default()
            .with_max_iterations(spec.tr_iterations)
            .with_linearised_trials(false);
        let rep = tr::minimize(&mut problem, &x0, &vb, &settings, ctl);
        if ctl.cancelled() {
            return None;
        }
        let count = problem.residual_count().max(1) as f64;
        let n = done.fetch_add(1, Ordering::Relaxed) + 1;
        if let Some(p) = control.progress {
            p(n, spec.starts);
        }
        let sol = Solution {
            objective: 2.0 * rep.cost / count,
            start_objective: 2.0 * start_cost / count,
            iterations: rep.iterations,
            evaluations: rep.evaluations,
        };
        Some((rep.x, sol))
    };
    let runs: Vec<Option<(Vec<f64>, Solution)>> =
        (0..spec.starts).into_par_iter().map(run).collect();
    let stopped = || -> Result<Option<AssessResult>, CalibError> {
        match ctl.stopped() {
            None => Ok(None),
            Some(Stop::TimeLimit) => Err(CalibError::TimeLimit),
            Some(Stop::Cancelled) => Ok(Some(AssessResult {
                method,
                objective: base.objective(),
                params: Vec::new(),
                solutions: Vec::new(),
                at_nominal: empty_identifiability(),
                at_solution: empty_identifiability(),
                cancelled: true,
                elapsed_ms: start.elapsed().as_secs_f64() * 1e3,
            })),
        }
    };
    if let Some(r) = stopped()? {
        return Ok(r);
    }
    let runs: Vec<(Vec<f64>, Solution)> = runs.into_iter().flatten().collect();
    let geo = robot.geometry();
    let params = (0..m)
        .map(|k| {
            let kind = selection.kinds[k];
            let to_user = |v: f64| if kind.is_angle() { v.to_degrees() } else { v };
            let nominal = geo.values[selection.indices[k]];
            let vals: Vec<f64> = runs.iter().map(|(x, _)| to_user(nominal + x[k])).collect();
            spread(kind, to_user(nominal), &vals, spec.threshold)
        })
        .collect();
    let mut problem = base.clone();
    let mut x_nom = vec![0.0; problem.dim()];
    if let Some((c, _)) = encoder {
        x_nom[m..].copy_from_slice(c.as_slice());
    }
    let at_nominal = stage2::identifiability(&mut problem, &x_nom, &selection.kinds);
    if let Some(r) = stopped()? {
        return Ok(r);
    }
    let best = runs
        .iter()
        .min_by(|a, b| a.1.objective.total_cmp(&b.1.objective))
        .map(|r| r.0.clone())
        .unwrap_or(x_nom);
    // Each start's frame variables are relative to its own reference: re-reference here.
    let best = if positions {
        problem.reframe(&best)
    } else {
        best
    };
    let at_solution = stage2::identifiability(&mut problem, &best, &selection.kinds);
    if let Some(r) = stopped()? {
        return Ok(r);
    }
    Ok(AssessResult {
        method,
        objective: base.objective(),
        params,
        solutions: runs.into_iter().map(|r| r.1).collect(),
        at_nominal,
        at_solution,
        cancelled: false,
        elapsed_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

fn empty_identifiability() -> Identifiability {
    Identifiability {
        rank: 0,
        condition_number: f64::NAN,
        singular_values: Vec::new(),
        unidentifiable: Vec::new(),
        dependent_groups: Vec::new(),
        recommended: Vec::new(),
    }
}

/// How far the encoder must be free to move to follow a base rotation (theta1) or lift (d1).
fn base_motion_reach(selection: &Selection, bounds: &BoundSettings, radius_xy: f64) -> f64 {
    selection
        .kinds
        .iter()
        .map(|k| match k {
            ParamKind::Theta(0) => 1.5 * radius_xy * bounds.half_width(*k),
            ParamKind::D(0) => 1.5 * bounds.half_width(*k),
            _ => 0.0,
        })
        .sum()
}

fn spread(kind: ParamKind, nominal: f64, vals: &[f64], threshold: f64) -> ParamSpread {
    let n = vals.len().max(1) as f64;
    let mean = vals.iter().sum::<f64>() / n;
    let variance = if vals.len() > 1 {
        vals.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    ParamSpread {
        kind,
        nominal,
        mean,
        variance,
        min: vals.iter().cloned().fold(f64::INFINITY, f64::min),
        max: vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
        flagged: variance > threshold,
    }
}
