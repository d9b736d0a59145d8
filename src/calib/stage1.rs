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
use super::solve::{Bounds, Control, Settings, Stop, tr};
use super::stage2;
use super::{Error, refuse};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};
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
) -> Result<(), Error> {
    stage2::check_points(robot, meas, selection)?;
    if spec.starts < 2 {
        return Err(refuse(
            "Stage 1 needs at least 2 starts to measure a variance",
        ));
    }
    Ok(())
}

/// Runs the SA-TR global search and the Jacobian analysis, under a watch of `control` (every
/// start's problem reads its interrupt) and telling its progress the share of starts done.
/// Past the deadline every start stops and the result is `Error::Stopped(Stop::TimeLimit)`;
/// a cancel still gives a result, with `cancelled` set.
pub fn assess(
    robot: &Robot,
    meas: &Measurements,
    selection: &Selection,
    bounds: &BoundSettings,
    spec: &AssessSpec,
    control: Control<'_>,
) -> Result<AssessResult, Error> {
    control.watch(|ctl| {
        let started = Instant::now();
        check(robot, meas, selection, spec)?;
        let search = Search::new(robot, meas, selection, bounds, spec, ctl)?;
        let runs: Vec<Option<(Vec<f64>, Solution)>> = (0..spec.starts)
            .into_par_iter()
            .map(|k| search.start(k))
            .collect();
        if let Some(r) = search.stopped(started)? {
            return Ok(r);
        }
        search.analyse(runs.into_iter().flatten().collect(), started)
    })
}

/// What every start shares: the base problem (its measurements and distance cache behind
/// `Arc`s), the box Omega (and the annealing's, frame variables held), the encoder's guess.
struct Search<'a> {
    robot: &'a Robot,
    selection: &'a Selection,
    spec: &'a AssessSpec,
    control: Control<'a>,
    method: Method,
    encoder: Option<(Vector3<f64>, f64)>,
    base: Problem,
    vb: Bounds,
    vb_search: Bounds,
    positions: bool,
    done: AtomicUsize,
}

impl<'a> Search<'a> {
    fn new(
        robot: &'a Robot,
        meas: &Measurements,
        selection: &'a Selection,
        bounds: &BoundSettings,
        spec: &'a AssessSpec,
        control: Control<'a>,
    ) -> Result<Self, Error> {
        let method = meas.method();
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
            .with_interrupt(control.interrupt());
        let vb = stage2::problem_bounds(&base, selection, bounds, encoder);
        let positions = base.objective() == Objective::Positions;
        // The annealing searches the errors only; the frame follows by a rigid fit.
        let mut vb_search = vb.clone();
        if positions {
            for k in selection.len()..vb.lower.len() {
                vb_search.lower[k] = 0.0;
                vb_search.upper[k] = 0.0;
            }
        }
        Ok(Search {
            robot,
            selection,
            spec,
            control,
            method,
            encoder,
            base,
            vb,
            vb_search,
            positions,
            done: AtomicUsize::new(0),
        })
    }

    /// Start `k`: an annealing run (or a uniform point) polished by the trust region; `None`
    /// once the work is stopped.
    fn start(&self, k: usize) -> Option<(Vec<f64>, Solution)> {
        let (spec, ctl) = (self.spec, self.control);
        if ctl.cancelled() {
            return None;
        }
        // Shares `base`'s measurements and distance cache; only the scratch is copied.
        let mut problem = self.base.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
        rng.set_stream(k as u64);
        problem.set_profile_frame(self.positions);
        let x0 = match spec.starts_from {
            StartsFrom::Sa => anneal(&mut problem, &self.vb_search, &spec.sa, &mut rng, ctl).0,
            StartsFrom::Uniform => uniform_point(&self.vb_search, &mut rng),
        };
        problem.set_profile_frame(false);
        let x0 = if self.positions {
            problem.reframe(&x0)
        } else {
            x0
        };
        if ctl.cancelled() {
            return None;
        }
        let start_cost = problem.cost(&x0);
        let settings = Settings::default()
            .with_max_iterations(spec.tr_iterations)
            .with_linearised_trials(false);
        let rep = tr::minimize(&mut problem, &x0, &self.vb, &settings, ctl);
        if ctl.cancelled() {
            return None;
        }
        let count = problem.residual_count().max(1) as f64;
        let n = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        ctl.report(n as f64 / spec.starts.max(1) as f64);
        let sol = Solution {
            objective: 2.0 * rep.cost / count,
            start_objective: 2.0 * start_cost / count,
            iterations: rep.iterations,
            evaluations: rep.evaluations,
        };
        Some((rep.x, sol))
    }

    /// Past the deadline `Err`; on a cancel the cancelled (empty) result; else `None`.
    fn stopped(&self, started: Instant) -> Result<Option<AssessResult>, Error> {
        match self.control.stopped() {
            None => Ok(None),
            Some(Stop::TimeLimit) => Err(Stop::TimeLimit.into()),
            Some(Stop::Cancelled) => Ok(Some(AssessResult {
                method: self.method,
                objective: self.base.objective(),
                params: Vec::new(),
                solutions: Vec::new(),
                at_nominal: empty_identifiability(),
                at_solution: empty_identifiability(),
                cancelled: true,
                elapsed_ms: started.elapsed().as_secs_f64() * 1e3,
            })),
        }
    }

    /// Each parameter's spread across the polished starts, in user units.
    fn spreads(&self, runs: &[(Vec<f64>, Solution)]) -> Vec<ParamSpread> {
        let (geo, sel) = (self.robot.geometry(), self.selection);
        (0..sel.len())
            .map(|k| {
                let kind = sel.kinds[k];
                let to_user = |v: f64| kind.to_user(v);
                let nominal = geo.values[sel.indices[k]];
                let vals: Vec<f64> = runs.iter().map(|(x, _)| to_user(nominal + x[k])).collect();
                spread(kind, to_user(nominal), &vals, self.spec.threshold)
            })
            .collect()
    }

    /// The spreads and the Jacobian analysis at nominal and at the best solution.
    fn analyse(
        &self,
        runs: Vec<(Vec<f64>, Solution)>,
        started: Instant,
    ) -> Result<AssessResult, Error> {
        let (m, kinds) = (self.selection.len(), &self.selection.kinds);
        let params = self.spreads(&runs);
        let mut problem = self.base.clone();
        let mut x_nom = vec![0.0; problem.dim()];
        if let Some((c, _)) = self.encoder {
            x_nom[m..].copy_from_slice(c.as_slice());
        }
        let at_nominal = stage2::identifiability(&mut problem, &x_nom, kinds);
        if let Some(r) = self.stopped(started)? {
            return Ok(r);
        }
        let best = runs
            .iter()
            .min_by(|a, b| a.1.objective.total_cmp(&b.1.objective))
            .map(|r| r.0.clone())
            .unwrap_or(x_nom);
        // Each start's frame variables are relative to its own reference: re-reference here.
        let best = if self.positions {
            problem.reframe(&best)
        } else {
            best
        };
        let at_solution = stage2::identifiability(&mut problem, &best, kinds);
        if let Some(r) = self.stopped(started)? {
            return Ok(r);
        }
        Ok(AssessResult {
            method: self.method,
            objective: self.base.objective(),
            params,
            solutions: runs.into_iter().map(|r| r.1).collect(),
            at_nominal,
            at_solution,
            cancelled: false,
            elapsed_ms: started.elapsed().as_secs_f64() * 1e3,
        })
    }
}

fn empty_identifiability() -> Identifiability {
    Identifiability {
        rank: 0,
        condition_number: f64::NAN,
        singular_values: Vec::new(),
        unidentifiable: Vec::new(),
        dependent_groups: Vec::new(),
        recommended: Vec::new(),
        correlated: Vec::new(),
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
