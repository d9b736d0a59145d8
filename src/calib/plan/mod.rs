//! Experiment design: which poses to measure before the measurement.
//!
//! The goal is the expected position error of the calibrated robot over the workspace, not a
//! determinant: with `Cov(N) = sigma^2 H^-1 ...` the predicted covariance of the estimate from
//! poses `N` (`predict`, the same objective and model Stage 2 will fit) and `W` the mean
//! aligned-error weight over validation poses drawn in the same limits and box, the criterion is
//! the I-optimal (integrated variance) `E|e|^2 = tr(W Cov(N))`. Candidate poses are drawn
//! uniformly within the joint limits, kept when the tool point lies in the workspace box; a
//! greedy pass and Fedorov exchange (`design`) choose `N` of them. The random baseline is the
//! mean over several designs of `N` poses drawn from the same distribution.
//!
//! 1DCAL also needs the encoder: a grid of locations around the candidates' tool points (none
//! inside the robot's column or within `ENCODER_CLEARANCE_MM` of a tool point) is scored by a
//! greedy design each, and the best one proposed.

pub mod design;
pub mod predict;
mod sample;

use super::objective::Objective;
use super::params::{Method, Selection};
use super::robots::Robot;
use super::solve::Control;
use super::{Error, refuse};
use design::{Design, trace_product};
use nalgebra::{DMatrix, Vector3};
use predict::Linear;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sample::{propose_encoder, sample};

/// Default noise: 20 um per axis (3D) or radially (1D), a laser tracker's order.
pub const DEFAULT_NOISE_MM: f64 = 0.02;
/// Default candidate count.
pub const DEFAULT_CANDIDATES: usize = 2000;
/// Validation poses the criterion averages over.
pub const VALIDATION_POSES: usize = 300;
/// Random designs the baseline averages over.
pub const RANDOM_DESIGNS: usize = 20;
/// Most candidates.
pub const MAX_CANDIDATES: usize = 50_000;
/// Most poses a plan may hold.
pub const MAX_POINTS: usize = 2_000;
/// Joint half-range assumed when a robot has no limits (that of `kincal simulate`), degrees.
pub const DEFAULT_HALF_RANGE_DEG: f64 = 75.0;
/// An encoder location must be this far from every candidate tool point, mm.
pub const ENCODER_CLEARANCE_MM: f64 = 150.0;
/// Candidates used to compare encoder locations.
pub(crate) const ENCODER_SEARCH_CANDIDATES: usize = 600;

/// How many poses: a number, or the fewest that reach a target error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Goal {
    Points(usize),
    /// RMS validation error to reach (mm) and the most poses to try.
    Target {
        rms_mm: f64,
        max_points: usize,
    },
}

/// What to plan.
#[derive(Debug, Clone)]
pub struct PlanSpec {
    pub method: Method,
    pub objective: Objective,
    pub selection: Selection,
    pub goal: Goal,
    pub candidates: usize,
    pub noise_mm: f64,
    pub seed: u64,
    /// Joint limits `[min, max]` in radians, one per joint.
    pub limits: Vec<[f64; 2]>,
    /// Tool-point box `[[xmin, xmax], [ymin, ymax], [zmin, zmax]]` in mm (base frame).
    pub workspace: Option<[[f64; 2]; 3]>,
    /// 1D: a fixed encoder location (mm, base frame); `None` to propose one.
    pub encoder: Option<Vector3<f64>>,
    /// Also compute predicted error against N (planned and random) for a plot.
    pub curve: bool,
}

/// One parameter's predicted standard error, in mm or degrees.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamPrediction {
    pub name: String,
    pub unit: &'static str,
    pub planned: f64,
    pub random: f64,
}

/// A point of the error-against-N curve (mm).
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePoint {
    pub points: usize,
    pub planned_mm: f64,
    pub random_mm: f64,
}

/// The plan and its predictions.
#[derive(Debug, Clone)]
pub struct PlanResult {
    /// The chosen poses, row-major `points x joints`, radians.
    pub q: Vec<f64>,
    pub points: usize,
    /// Nominal tool points of the poses, mm.
    pub tool_points: Vec<Vector3<f64>>,
    pub params: Vec<ParamPrediction>,
    /// Predicted RMS aligned position error over the workspace, mm.
    pub predicted_rms_mm: f64,
    /// The same for random poses in the same limits and box (mean over `random_designs`).
    pub random_rms_mm: f64,
    pub random_designs: usize,
    pub encoder: Option<Vector3<f64>>,
    pub encoder_proposed: bool,
    pub curve: Vec<CurvePoint>,
    /// `Goal::Target`: whether the target was reached within `max_points`.
    pub target_reached: Option<bool>,
    pub min_points: usize,
    pub candidates: usize,
    pub swaps: usize,
}

/// Fewest poses Stage 2 accepts: twice the unknowns (§4.3), the encoder's three included.
pub fn min_points(method: Method, selection: &Selection) -> usize {
    2 * (selection.len() + if method == Method::OneD { 3 } else { 0 })
}

/// The limits a plan uses: the robot's, else the simulator's default half-range.
pub fn default_limits(robot: &Robot) -> Vec<[f64; 2]> {
    robot.limits.clone().unwrap_or_else(|| {
        let h = DEFAULT_HALF_RANGE_DEG.to_radians();
        vec![[-h, h]; robot.joints()]
    })
}

/// Checks a plan before it runs (a plan job is checked before it is queued); the fewest points.
pub fn check(spec: &PlanSpec, robot: &Robot) -> Result<usize, Error> {
    if spec.selection.is_empty() {
        return Err(refuse("no parameters to plan for"));
    }
    super::stage2::check_visible(&spec.selection)?;
    if !(spec.noise_mm.is_finite() && spec.noise_mm > 0.0 && spec.noise_mm <= 100.0) {
        return Err(refuse(format!(
            "noise must be a positive number of mm up to 100, got {}",
            spec.noise_mm
        )));
    }
    if spec.limits.len() != robot.joints() {
        return Err(refuse(format!(
            "{} joint limits for a robot of {} joints",
            spec.limits.len(),
            robot.joints()
        )));
    }
    let min = min_points(spec.method, &spec.selection);
    let want = match spec.goal {
        Goal::Points(n) => n,
        Goal::Target { rms_mm, max_points } => {
            if !(rms_mm.is_finite() && rms_mm > 0.0) {
                return Err(refuse(format!(
                    "the target must be a positive error, got {rms_mm} mm"
                )));
            }
            max_points
        }
    };
    if want < min {
        return Err(refuse(format!(
            "{want} points are too few: {} unknowns need at least {min} (twice the unknowns, §4.3)",
            min / 2
        )));
    }
    if want > MAX_POINTS {
        return Err(refuse(format!(
            "at most {MAX_POINTS} points can be planned, asked for {want}"
        )));
    }
    if spec.candidates < 2 * want || spec.candidates > MAX_CANDIDATES {
        return Err(refuse(format!(
            "candidates must be at least twice the points ({}) and at most {MAX_CANDIDATES}, got {}",
            2 * want,
            spec.candidates
        )));
    }
    Ok(min)
}

/// Predicted mean squared error (mm^2) and variances (core units^2) at poses `q`.
fn predict(lin: &Linear, w: &DMatrix<f64>, q: &[f64], noise: f64) -> Option<(f64, Vec<f64>)> {
    let cov = lin.covariance(q)? * (noise * noise);
    let var = (0..cov.nrows()).map(|k| cov[(k, k)]).collect();
    Some((trace_product(w, &cov), var))
}

/// Mean over `designs` random designs of `points` poses: MSE and variances (`None` if none of
/// them could identify the parameters).
fn random_baseline(
    lin: &Linear,
    spec: &PlanSpec,
    w: &DMatrix<f64>,
    points: usize,
    designs: usize,
    rng: &mut ChaCha8Rng,
) -> Result<(f64, Vec<f64>), Error> {
    let (mut mse, mut var, mut ok) = (0.0, vec![0.0; lin.errors()], 0usize);
    for _ in 0..designs {
        let q = sample(lin, spec, points, rng)?;
        if let Some((e, v)) = predict(lin, w, &q, spec.noise_mm) {
            mse += e;
            var.iter_mut().zip(&v).for_each(|(a, b)| *a += b);
            ok += 1;
        }
    }
    if ok == 0 {
        return Ok((f64::INFINITY, vec![f64::INFINITY; lin.errors()]));
    }
    Ok((
        mse / ok as f64,
        var.into_iter().map(|v| v / ok as f64).collect(),
    ))
}

fn pick(q: &[f64], joints: usize, idx: &[usize]) -> Vec<f64> {
    idx.iter()
        .flat_map(|&i| q[i * joints..(i + 1) * joints].iter().copied())
        .collect()
}

/// A greedy design of `n` poses from `cand_q` for `lin`, and its surrogate criterion.
pub(crate) fn greedy(
    lin: &Linear,
    cand_q: &[f64],
    w: &DMatrix<f64>,
    n: usize,
) -> Option<(Design, f64)> {
    let cands = lin.candidates(cand_q);
    let mut d = Design::new(&cands, lin.padded(w))?;
    d.grow(&cands, n);
    d.refresh();
    let c = d.criterion();
    Some((d, c))
}

/// `Err` once `control` says stop; else tells it the share `done` (0..1).
fn step(control: Control<'_>, done: f64) -> Result<(), Error> {
    control.checkpoint()?;
    control.report(done);
    Ok(())
}

/// Plans the poses, telling `control`'s progress the share done and stopping (with
/// `Error::Stopped`) once it says so.
pub fn plan(robot: &Robot, spec: &PlanSpec, control: Control<'_>) -> Result<PlanResult, Error> {
    let min = check(spec, robot)?;
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let mut lin = Linear {
        geometry: robot.geometry(),
        selection: spec.selection.indices.clone(),
        method: spec.method,
        objective: if spec.method == Method::OneD {
            Objective::Distances
        } else {
            spec.objective
        },
        encoder: spec.encoder,
    };
    let cand_q = sample(&lin, spec, spec.candidates, &mut rng)?;
    let val_q = sample(&lin, spec, VALIDATION_POSES, &mut rng)?;
    let w = lin.validation_weight(&val_q);
    let first = match spec.goal {
        Goal::Points(n) => n,
        Goal::Target { .. } => min,
    };
    let proposed = spec.method == Method::OneD && spec.encoder.is_none();
    step(control, 0.05)?;
    if proposed {
        lin.encoder = Some(propose_encoder(&lin, &cand_q, &w, first)?);
    }
    step(control, 0.15)?;
    let pool = Pool {
        lin: &lin,
        cand_q: &cand_q,
        cands: lin.candidates(&cand_q),
        w: &w,
        noise: spec.noise_mm,
    };
    check_rank(&lin, &pool.cands, &spec.selection)?;
    let (mut design, n, target_reached) = pool.grow(spec.goal, min, control)?;
    // The exchange optimises the design's information; for the distances objective that is a
    // surrogate, so the greedy design is kept if the exact prediction says it is better.
    step(control, 0.5)?;
    let Chosen { mse, var, q, swaps } = pool.exchange(&mut design, control)?;
    let (rmse, rvar) = random_baseline(&lin, spec, &w, n, RANDOM_DESIGNS, &mut rng)?;
    step(control, 0.85)?;
    let curve = if spec.curve {
        curve(&pool, spec, (min, n), &mut rng, control)?
    } else {
        Vec::new()
    };
    Ok(PlanResult {
        tool_points: lin.points(&q).0,
        q,
        points: n,
        params: predictions(&spec.selection, &var, &rvar),
        predicted_rms_mm: mse.sqrt(),
        random_rms_mm: rmse.sqrt(),
        random_designs: RANDOM_DESIGNS,
        encoder: lin.encoder,
        encoder_proposed: proposed,
        curve,
        target_reached,
        min_points: min,
        candidates: spec.candidates,
        swaps,
    })
}

/// The design kept: its predicted mean squared error (mm^2) and variances, its poses and the
/// exchange's swaps (0 when the greedy design is kept).
struct Chosen {
    mse: f64,
    var: Vec<f64>,
    q: Vec<f64>,
    swaps: usize,
}

/// What the design steps share: the linearisation, the candidate poses (and their rows) and
/// the validation weight.
struct Pool<'a> {
    lin: &'a Linear,
    cand_q: &'a [f64],
    cands: design::Candidates,
    w: &'a DMatrix<f64>,
    noise: f64,
}

impl Pool<'_> {
    /// The exact prediction for the candidates `idx`.
    fn exact(&self, idx: &[usize]) -> Option<(f64, Vec<f64>)> {
        let q = pick(self.cand_q, self.lin.geometry.joints, idx);
        predict(self.lin, self.w, &q, self.noise)
    }

    fn new_design(&self) -> Result<Design, Error> {
        Design::new(&self.cands, self.lin.padded(self.w))
            .ok_or_else(|| refuse("the candidate poses cannot identify the parameters"))
    }

    /// The greedy design for `goal`: its size and, for a target, whether it was reached (the
    /// fewest poses that reach it, by doubling by halves and bisection).
    fn grow(
        &self,
        goal: Goal,
        min: usize,
        control: Control<'_>,
    ) -> Result<(Design, usize, Option<bool>), Error> {
        let stop = || control.cancelled();
        let mut design = self.new_design()?;
        let (rms_mm, max_points) = match goal {
            Goal::Points(n) => {
                design.grow_until(&self.cands, n, &stop);
                return Ok((design, n, None));
            }
            Goal::Target { rms_mm, max_points } => (rms_mm, max_points),
        };
        let goal = rms_mm * rms_mm;
        let meets = |idx: &[usize]| self.exact(idx).is_some_and(|(e, _)| e <= goal);
        let (mut lo, mut hi) = (min - 1, min);
        design.grow(&self.cands, hi);
        while !meets(&design.chosen) && hi < max_points {
            step(control, 0.15 + 0.35 * hi as f64 / max_points as f64)?;
            lo = hi;
            hi = (hi + hi / 2).min(max_points);
            design.grow_until(&self.cands, hi, &stop);
        }
        let reached = meets(&design.chosen);
        if reached {
            while hi - lo > 1 {
                let mid = (lo + hi) / 2;
                if meets(&design.chosen[..mid]) {
                    hi = mid;
                } else {
                    lo = mid;
                }
            }
            let prefix = design.chosen[..hi].to_vec();
            design = Design::new(&self.cands, self.lin.padded(self.w))
                .ok_or_else(|| refuse("no design"))?;
            prefix.iter().for_each(|&i| design.add(&self.cands, i));
        }
        Ok((design, hi, Some(reached)))
    }

    /// Fedorov exchange on `design`, kept only if the exact prediction says it beats the greedy
    /// design: the prediction, the poses and the swaps made.
    fn exchange(&self, design: &mut Design, control: Control<'_>) -> Result<Chosen, Error> {
        let joints = self.lin.geometry.joints;
        let greedy_q = pick(self.cand_q, joints, &design.chosen);
        let greedy_pred = predict(self.lin, self.w, &greedy_q, self.noise);
        let swaps = design.exchange_until(&self.cands, &|| control.cancelled());
        step(control, 0.8)?;
        let exchanged_q = pick(self.cand_q, joints, &design.chosen);
        let exchanged_pred = predict(self.lin, self.w, &exchanged_q, self.noise);
        let chosen = |(mse, var), q, swaps| Ok(Chosen { mse, var, q, swaps });
        match (greedy_pred, exchanged_pred) {
            (Some(g), Some(e)) if g.0 < e.0 => chosen(g, greedy_q, 0),
            (_, Some(e)) => chosen(e, exchanged_q, swaps),
            (Some(g), None) => chosen(g, greedy_q, 0),
            (None, None) => Err(refuse(
                "the planned poses cannot identify the parameters (rank-deficient); choose fewer parameters",
            )),
        }
    }
}

/// Each parameter's predicted standard error, planned and random, in mm or degrees.
fn predictions(selection: &Selection, var: &[f64], rvar: &[f64]) -> Vec<ParamPrediction> {
    selection
        .kinds
        .iter()
        .enumerate()
        .map(|(k, kind)| {
            let conv = |v: f64| kind.to_user(v.max(0.0).sqrt());
            ParamPrediction {
                name: kind.name(),
                unit: kind.unit(),
                planned: conv(var[k]),
                random: conv(rvar[k]),
            }
        })
        .collect()
}

/// Refuses a selection the candidates cannot identify, naming the dependent parameters.
fn check_rank(lin: &Linear, cands: &design::Candidates, sel: &Selection) -> Result<(), Error> {
    let info = cands.mean_information();
    let d = lin.design_dim();
    let h: Vec<f64> = (0..d * d).map(|k| info[(k / d, k % d)]).collect();
    let protect: Vec<bool> = (0..d).map(|k| k >= sel.len()).collect();
    let tool: Vec<bool> = (0..d)
        .map(|k| k < sel.len() && sel.kinds[k].is_tool())
        .collect();
    let id = super::identify::analyze(&h, d, &protect, &tool);
    let name = |k: usize| {
        if k < sel.len() {
            sel.kinds[k].name()
        } else {
            "the device frame or encoder".to_string()
        }
    };
    if let Some(k) = id.unidentifiable.first() {
        return Err(refuse(format!(
            "no pose in these limits moves the measurement when {} changes: remove it or widen the limits",
            name(*k)
        )));
    }
    if let Some(g) = id.dependent_groups.first() {
        let names: Vec<String> = g.iter().map(|&k| name(k)).collect();
        return Err(refuse(format!(
            "{} are linearly dependent for every pose: freeze one of them (a model dh- or dh-- does)",
            names.join(", ")
        )));
    }
    Ok(())
}

/// Predicted error against N: greedy designs (nested) and random ones, from the fewest poses
/// to about twice the plan's.
fn curve(
    pool: &Pool<'_>,
    spec: &PlanSpec,
    (min, n): (usize, usize),
    rng: &mut ChaCha8Rng,
    control: Control<'_>,
) -> Result<Vec<CurvePoint>, Error> {
    let (lin, w) = (pool.lin, pool.w);
    let top = (2 * n).max(3 * min).min(spec.candidates / 2).max(min);
    let Some((mut d, _)) = greedy(lin, pool.cand_q, w, min) else {
        return Ok(Vec::new());
    };
    let steps = 10usize;
    let ratio = (top as f64 / min as f64).powf(1.0 / (steps - 1) as f64);
    let mut ns: Vec<usize> = (0..steps)
        .map(|k| (min as f64 * ratio.powi(k as i32)).round() as usize)
        .collect();
    ns.push(n);
    ns.sort_unstable();
    ns.dedup();
    let mut out = Vec::new();
    let steps = ns.len();
    for (k, m) in ns.into_iter().enumerate() {
        step(control, 0.85 + 0.15 * k as f64 / steps as f64)?;
        d.grow_until(&pool.cands, m, &|| control.cancelled());
        let planned = pool.exact(&d.chosen).map_or(f64::INFINITY, |(e, _)| e);
        let (random, _) = random_baseline(lin, spec, w, m, 4, rng)?;
        out.push(CurvePoint {
            points: m,
            planned_mm: planned.sqrt(),
            random_mm: random.sqrt(),
        });
    }
    Ok(out)
}
