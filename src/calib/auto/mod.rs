//! `--model auto`: choose the error parameters from the calibration data alone, by K-fold
//! cross-validation over poses.
//!
//! Candidates: DH(-)(-) and DH(-) with the tool, built from the robot's structure by §3.1's
//! guidelines; for 3D data also the identifiable set of the full DH model (the rank analysis'
//! recommendation) and the nested sets along its pivot order (largest share of the residual
//! first, so every prefix has full rank); for 3D data again DH(-)(-), DH(-) and the
//! identifiable set each with the pose-dependent joint errors: with the compliance of every
//! joint gravity loads (`+c`), with the harmonics 1..2 of every joint (`+h`), and with both
//! (`+ch`), each reduced to the part the rank analysis identifies, and the best-scoring of
//! these once more without the terms whose estimate on all the data lies within two standard
//! errors of zero (`-significant`); and the nominal robot itself. The geometric sets stay candidates, so the choice can never be worse than geometry
//! alone by cross-validation. Radial (1D) data see one
//! direction of each point only, and a set drawn from the data by how much of the radial
//! residual it explains is drawn for exactly what the cross-validation then scores, the radial
//! direction, while its motion in the two unmeasured directions is judged by nothing: so for 1D
//! data the candidates are the structural models alone (each reduced to the part the radial
//! Jacobian identifies, with the encoder located), as 1DCAL is calibrated in §4.2 (Tables 4.6,
//! 4.7), and the nominal robot. Each candidate is fitted on K-1 folds and scored on the held-out
//! fold: 3D data by the distance of each held-out point from its prediction through the device
//! frame fitted on the training folds (the positions objective, O(N) per evaluation), 1D data by
//! the radial residual to the encoder located on the training folds. Repeated readings of one
//! pose stay in one fold. The cross-validated error is the RMS over every held-out point.
//!
//! The rule: the smallest candidate whose error is within `PARSIMONY` of the best; the nominal
//! robot if no candidate beats it. A 1D candidate must also show that the data saw its
//! correction: the non-rigid part of the motion it gives the calibration points may be at most
//! `UNSEEN_RATIO` times its radial gain `sqrt(cv_nominal^2 - cv^2)` (for errors in random
//! directions the ratio is `sqrt(3)`); a correction moving the points mostly where the encoder
//! cannot see is refused. A parameter that ends on its bound is a finding: its bound is doubled
//! (up to `WIDEN_STEPS` times) for as long as cross-validation improves by more than
//! `PARSIMONY`. Below §4.3's "twice the unknowns" rule a candidate is kept only if it has full
//! rank in every fold, and the result says by how much the rule was missed.

mod candidates;
mod cv;

pub use cv::fold_of_rows;

use super::kinematics::ParamKind;
use super::objective::{Measurements, Objective};
use super::params::{BoundSettings, Method, Selection};
use super::robots::Robot;
use super::solve::{Control, SolverKind};
use super::stage2;
use super::{Error, refuse};
use candidates::candidates;
use cv::{Cv, held_at_bound, shape_change, significant_part};

/// Folds of the cross-validation (fewer when there are fewer poses).
pub const DEFAULT_FOLDS: usize = 5;
/// A smaller candidate wins when its error is within this fraction of the best.
pub const PARSIMONY: f64 = 0.01;
/// How many times a bound that holds a parameter may be doubled.
pub const WIDEN_STEPS: usize = 3;
/// 1D data: the largest ratio of a correction's non-rigid point motion to its radial gain
/// (twice the isotropic `sqrt(3)`) before the correction counts as unseen by the data.
pub const UNSEEN_RATIO: f64 = 2.0 * 1.732_050_807_568_877_2;

/// Settings of the automatic choice.
#[derive(Debug, Clone, PartialEq)]
pub struct AutoSpec {
    pub folds: usize,
    /// Seed of the pose-to-fold assignment.
    pub seed: u64,
    pub solver: SolverKind,
}

impl Default for AutoSpec {
    fn default() -> Self {
        AutoSpec {
            folds: DEFAULT_FOLDS,
            seed: 1,
            solver: SolverKind::TrustRegion,
        }
    }
}

/// One candidate and how it cross-validated.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// `dh--`, `dh-`, `identifiable`, `pivot-K` (the first K along the pivot order), `nominal`.
    pub name: String,
    pub selection: Selection,
    /// Unknowns including the encoder (1D); the positions frame is not counted.
    pub unknowns: usize,
    /// Cross-validated RMS, mm (`None` when the candidate could not be fitted in some fold).
    pub cv_rms: Option<f64>,
    pub fold_rms: Vec<f64>,
    /// Why it was not scored, if it was not.
    pub note: Option<String>,
}

/// A bound widened by the choice (user units: mm or degrees).
#[derive(Debug, Clone, PartialEq)]
pub struct Widened {
    pub kind: ParamKind,
    pub from: f64,
    pub to: f64,
}

/// The choice and everything behind it.
#[derive(Debug, Clone, PartialEq)]
pub struct AutoChoice {
    pub candidates: Vec<Candidate>,
    /// Index into `candidates`.
    pub chosen: usize,
    pub reason: String,
    pub folds: usize,
    pub poses: usize,
    /// Bounds after widening.
    pub bounds: BoundSettings,
    pub widened: Vec<Widened>,
    /// Cross-validated RMS of the chosen set after widening, mm.
    pub cv_rms: f64,
    /// When the chosen set has fewer poses than twice its unknowns: (unknowns, poses needed).
    pub below_rule: Option<(usize, usize)>,
}

impl AutoChoice {
    pub fn selection(&self) -> &Selection {
        &self.candidates[self.chosen].selection
    }
}

/// Chooses the parameter set by cross-validation (and widens bounds that hold parameters).
/// Cancellation and the deadline are checked before each candidate, fold fit and widening
/// step (and inside every fit): a stopped choice returns `Error::Stopped`. `control`'s
/// progress gets the share of candidates scored.
pub fn choose(
    robot: &Robot,
    meas: &Measurements,
    bounds: &BoundSettings,
    spec: &AutoSpec,
    control: Control<'_>,
) -> Result<AutoChoice, Error> {
    let poses = check_poses(robot, meas)?;
    let cv = Cv::new(robot, meas, spec, control.without_progress());
    let mut scored = score_candidates(&cv, bounds, control)?;
    let nominal = scored.len() - 1;
    let nominal_rms = scored[nominal].cv_rms.unwrap_or(f64::INFINITY);
    if meas.method() == Method::OneD {
        refuse_unseen(&mut scored, nominal_rms, bounds, &cv)?;
    }
    let (chosen, reason) = pick(&scored, nominal_rms, cv.folds);
    let (final_bounds, widened, cv_rms) = widen(&scored[chosen], bounds, &cv)?;
    control.checkpoint()?;
    let unknowns = scored[chosen].unknowns;
    let below_rule = (poses < 2 * unknowns).then_some((unknowns, 2 * unknowns));
    Ok(AutoChoice {
        candidates: scored,
        chosen,
        reason,
        folds: cv.folds,
        poses,
        bounds: final_bounds,
        widened,
        cv_rms,
        below_rule,
    })
}

/// The distinct poses, refusing data too small to cross-validate.
fn check_poses(robot: &Robot, meas: &Measurements) -> Result<usize, Error> {
    stage2::check_minimum(
        robot,
        meas,
        &Selection::new(Vec::new(), robot.joints()),
        Objective::Positions,
    )?;
    let poses = meas.distinct_poses();
    if poses < 6 {
        return Err(refuse(format!(
            "model auto needs at least 6 distinct poses to cross-validate, got {poses}"
        )));
    }
    Ok(poses)
}

/// Every candidate cross-validated, the nominal robot last; progress is the share scored.
fn score_candidates(
    cv: &Cv<'_>,
    bounds: &BoundSettings,
    control: Control<'_>,
) -> Result<Vec<Candidate>, Error> {
    let extra = if cv.meas.method() == Method::OneD {
        3
    } else {
        0
    };
    let list = candidates(cv.robot, cv.meas, cv.control)?;
    let total = list.len();
    let mut scored: Vec<Candidate> = Vec::with_capacity(total);
    for (done, (name, selection)) in list.into_iter().enumerate() {
        control.checkpoint()?;
        control.report(done as f64 / total as f64);
        let unknowns = selection.len() + extra;
        scored.push(Candidate::scored(name, selection, unknowns, cv, bounds));
    }
    control.checkpoint()?;
    prune_joint_errors(&mut scored, cv, bounds)?;
    Ok(scored)
}

/// Adds the best-scoring candidate with pose-dependent terms again without those of its terms
/// the data do not hold (`significant_part`), before the nominal robot (the last).
fn prune_joint_errors(
    scored: &mut Vec<Candidate>,
    cv: &Cv<'_>,
    bounds: &BoundSettings,
) -> Result<(), Error> {
    let Some(best) = scored
        .iter()
        .filter(|c| c.selection.kinds.iter().any(|k| k.is_nongeometric()))
        .filter(|c| c.cv_rms.is_some())
        .min_by(|a, b| {
            a.cv_rms
                .unwrap_or(f64::INFINITY)
                .total_cmp(&b.cv_rms.unwrap_or(f64::INFINITY))
        })
        .cloned()
    else {
        return Ok(());
    };
    let pruned = match significant_part(&best.selection, bounds, cv) {
        Ok(Some(sel)) => sel,
        Ok(None) | Err(Error::Refused(_)) => return Ok(()),
        Err(e) => return Err(e),
    };
    cv.control.checkpoint()?;
    let unknowns = pruned.len() + best.unknowns - best.selection.len();
    let name = format!("{}-significant", best.name);
    let at = scored.len() - 1;
    scored.insert(at, Candidate::scored(name, pruned, unknowns, cv, bounds));
    Ok(())
}

impl Candidate {
    /// `selection` cross-validated under `bounds`, with why it was not scored if it was not.
    fn scored(
        name: String,
        selection: Selection,
        unknowns: usize,
        cv: &Cv<'_>,
        bounds: &BoundSettings,
    ) -> Self {
        let (cv_rms, fold_rms, note) = match cv.score(&selection, bounds) {
            Ok((rms, fold_rms)) => (Some(rms), fold_rms, None),
            Err(e) => (None, Vec::new(), Some(e.to_string())),
        };
        Candidate {
            name,
            selection,
            unknowns,
            cv_rms,
            fold_rms,
            note,
        }
    }
}

/// 1D data: unscores each candidate whose correction moves the points mostly where the encoder
/// cannot see (non-rigid motion over `UNSEEN_RATIO` times its radial gain).
fn refuse_unseen(
    scored: &mut [Candidate],
    nominal_rms: f64,
    bounds: &BoundSettings,
    cv: &Cv<'_>,
) -> Result<(), Error> {
    for c in scored.iter_mut().filter(|c| !c.selection.is_empty()) {
        let Some(rms) = c.cv_rms.filter(|r| *r < nominal_rms) else {
            continue;
        };
        let gain = (nominal_rms * nominal_rms - rms * rms).sqrt();
        let shape = shape_change(&c.selection, bounds, cv);
        if let Err(e @ Error::Stopped(_)) = shape {
            return Err(e);
        }
        if let Ok(shape) = shape
            && shape > UNSEEN_RATIO * gain
        {
            c.note = Some(format!(
                "moves the points {shape:.3} mm (non-rigid RMS) for a radial gain of {gain:.3} mm: {:.1} times, more than {UNSEEN_RATIO:.2}, so mostly where the encoder cannot see",
                shape / gain
            ));
            c.cv_rms = None;
        }
    }
    Ok(())
}

/// The rule: the smallest candidate within `PARSIMONY` of the best, else the nominal robot
/// (the last); its index and the reason in words.
fn pick(scored: &[Candidate], nominal_rms: f64, folds: usize) -> (usize, String) {
    let best = scored
        .iter()
        .filter_map(|c| c.cv_rms)
        .fold(f64::INFINITY, f64::min);
    if best.partial_cmp(&nominal_rms) != Some(std::cmp::Ordering::Less) {
        return (
            scored.len() - 1,
            format!(
                "no parameter set predicts held-out poses better than the nominal robot ({}-fold cross-validated RMS {:.4} mm), so nothing is changed",
                folds, nominal_rms
            ),
        );
    }
    let rms = |i: usize| scored[i].cv_rms.unwrap_or(f64::INFINITY);
    let pick = (0..scored.len())
        .filter(|&i| {
            scored[i]
                .cv_rms
                .is_some_and(|r| r <= best * (1.0 + PARSIMONY))
        })
        .min_by(|&a, &b| {
            scored[a]
                .unknowns
                .cmp(&scored[b].unknowns)
                .then(rms(a).total_cmp(&rms(b)))
        })
        .expect("the best candidate qualifies");
    let c = &scored[pick];
    (
        pick,
        format!(
            "{} ({} parameters) is the smallest set within {:.0}% of the best {}-fold cross-validated RMS ({:.4} mm against the best {:.4} mm; nominal {:.4} mm)",
            c.name,
            c.selection.len(),
            PARSIMONY * 100.0,
            folds,
            c.cv_rms.unwrap_or(f64::NAN),
            best,
            nominal_rms
        ),
    )
}

/// Doubles the bounds that hold the chosen set's parameters for as long as cross-validation
/// improves by more than `PARSIMONY` (at most `WIDEN_STEPS` times): the bounds, what was
/// widened, and the chosen set's cross-validated RMS under them.
fn widen(
    chosen: &Candidate,
    bounds: &BoundSettings,
    cv: &Cv<'_>,
) -> Result<(BoundSettings, Vec<Widened>, f64), Error> {
    let selection = &chosen.selection;
    let mut final_bounds = bounds.clone();
    let mut widened: Vec<Widened> = Vec::new();
    let mut cv_rms = chosen.cv_rms.unwrap_or(f64::NAN);
    if selection.is_empty() {
        return Ok((final_bounds, widened, cv_rms));
    }
    for _ in 0..WIDEN_STEPS {
        cv.control.checkpoint()?;
        let held = held_at_bound(selection, &final_bounds, cv)?;
        if held.is_empty() {
            break;
        }
        let mut trial = final_bounds.clone();
        let mut step = Vec::new();
        for k in held {
            let from = user_width(&final_bounds, k);
            let to = 2.0 * from;
            trial.overrides.retain(|(o, _)| *o != k);
            trial.overrides.push((k, to));
            step.push(Widened { kind: k, from, to });
        }
        match cv.score(selection, &trial) {
            Ok((rms, _)) if rms < cv_rms * (1.0 - PARSIMONY) => {
                cv_rms = rms;
                final_bounds = trial;
                for w in step {
                    match widened.iter_mut().find(|v| v.kind == w.kind) {
                        Some(v) => v.to = w.to,
                        None => widened.push(w),
                    }
                }
            }
            _ => break,
        }
    }
    Ok((final_bounds, widened, cv_rms))
}

/// A half-width of Omega in user units (mm or degrees).
fn user_width(b: &BoundSettings, k: ParamKind) -> f64 {
    k.to_user(b.half_width(k))
}
