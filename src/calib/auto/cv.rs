//! The K-fold cross-validation over poses that scores a candidate (see the parent module): the
//! poses dealt to folds, one fit per fold on the others, and the held-out error of each row,
//! the distance of a 3D point from its prediction through the fitted device frame or the
//! radial residual to the fitted encoder; the RMS over all held-out rows. A 6D row adds its
//! orientation error (rad) times `sigma_p / sigma_o` (mm per rad), the weight the positions
//! objective gives it, so the choice uses both (position-only data scores as before).

use super::AutoSpec;
use crate::calib::Error;
use crate::calib::kinematics::{Frames, ParamKind, frames_into_target, tool_rotation};
use crate::calib::objective::{self, MeasuredValues, Measurements, Objective};
use crate::calib::params::{BoundSettings, Method, Selection};
use crate::calib::refuse;
use crate::calib::rigid::fit_rigid;
use crate::calib::robots::Robot;
use crate::calib::solve::{Control, Settings, SolverKind, Termination};
use crate::calib::stage2::{self, Stage2Input};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Pose-to-fold assignment: the distinct poses shuffled with `seed`, dealt round-robin.
pub fn fold_of_rows(meas: &Measurements, folds: usize, seed: u64) -> (usize, Vec<usize>) {
    let poses = meas.distinct_poses();
    let k = folds.clamp(2, poses.max(2));
    let mut order: Vec<usize> = (0..poses).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let mut fold_of_pose = vec![0; poses];
    for (rank, &p) in order.iter().enumerate() {
        fold_of_pose[p] = rank % k;
    }
    (k, meas.pose.iter().map(|&p| fold_of_pose[p]).collect())
}

/// Why a candidate could not be scored (its `note`).
#[derive(Debug, thiserror::Error)]
pub(super) enum Unscored {
    #[error("fold {fold}: {error}")]
    Fit { fold: usize, error: Error },
    #[error("fold {0}: the fit diverged")]
    Diverged(usize),
    #[error("positions fit without a frame")]
    NoFrame,
}

/// Everything the cross-validation needs, fixed across candidates.
pub(super) struct Cv<'a> {
    pub(super) robot: &'a Robot,
    pub(super) meas: &'a Measurements,
    pub(super) folds: usize,
    train: Vec<Measurements>,
    test: Vec<Vec<usize>>,
    solver: SolverKind,
    pub(super) control: Control<'a>,
}

impl<'a> Cv<'a> {
    /// The folds of `meas` (poses dealt by `spec.seed`): each one's training data and rows.
    pub(super) fn new(
        robot: &'a Robot,
        meas: &'a Measurements,
        spec: &AutoSpec,
        control: Control<'a>,
    ) -> Self {
        let (folds, fold_of) = fold_of_rows(meas, spec.folds, spec.seed);
        let rows = meas.points();
        let train = (0..folds)
            .map(|f| meas.subset(&(0..rows).filter(|&i| fold_of[i] != f).collect::<Vec<_>>()))
            .collect();
        let test = (0..folds)
            .map(|f| (0..rows).filter(|&i| fold_of[i] == f).collect())
            .collect();
        Cv {
            robot,
            meas,
            folds,
            train,
            test,
            solver: spec.solver,
            control,
        }
    }
}

impl Cv<'_> {
    fn objective(&self) -> Objective {
        match self.meas.method() {
            Method::ThreeD => Objective::Positions,
            Method::OneD => Objective::Distances,
        }
    }

    /// Held-out RMS of `selection` under `bounds`, per fold and pooled.
    pub(super) fn score(
        &self,
        selection: &Selection,
        bounds: &BoundSettings,
    ) -> Result<(f64, Vec<f64>), Unscored> {
        let parts: Vec<Result<(f64, usize), Unscored>> = (0..self.folds)
            .into_par_iter()
            .map(|f| self.fold(f, selection, bounds))
            .collect();
        let mut fold_rms = Vec::with_capacity(self.folds);
        let (mut ss, mut count) = (0.0, 0usize);
        for p in parts {
            let (s, c) = p?;
            fold_rms.push((s / c.max(1) as f64).sqrt());
            ss += s;
            count += c;
        }
        Ok(((ss / count.max(1) as f64).sqrt(), fold_rms))
    }

    /// One fit of `selection` on `meas` (all or part of the data) with the CV's objective.
    fn fit_on(
        &self,
        meas: &Measurements,
        selection: &Selection,
        bounds: &BoundSettings,
        settings: Settings,
    ) -> Result<stage2::Fitted, Error> {
        let input = Stage2Input {
            robot: self.robot,
            meas,
            selection,
            bounds,
            solver: self.solver,
            settings,
            objective: self.objective(),
            relax_points_rule: true,
        };
        stage2::fit(&input, self.control)
    }

    /// Sum of squared held-out errors of fold `f`, and their count.
    fn fold(
        &self,
        f: usize,
        selection: &Selection,
        bounds: &BoundSettings,
    ) -> Result<(f64, usize), Unscored> {
        let settings = Settings::default().with_max_iterations(100);
        let fitted = self
            .fit_on(&self.train[f], selection, bounds, settings)
            .map_err(|error| Unscored::Fit { fold: f + 1, error })?;
        if matches!(fitted.report.termination, Termination::NonFinite) {
            return Err(Unscored::Diverged(f + 1));
        }
        let x = &fitted.report.x;
        let geo = fitted.problem.geometry_at(x);
        let m = selection.len();
        let mut frames = Frames::with_joints(geo.joints);
        let frame = fitted.problem.frame_at(x);
        let mut ss = 0.0;
        for &i in &self.test[f] {
            frames_into_target(&geo, self.meas.q_row(i), self.meas.target[i], &mut frames);
            let p = frames.point;
            let e = match &self.meas.values {
                MeasuredValues::Points(pts) => {
                    let (r, t) = frame.ok_or(Unscored::NoFrame)?;
                    if let Some(mi) = &self.meas.rotation[i] {
                        // 6D: the orientation error too, in mm by the noise ratio.
                        let rm = tool_rotation(&frames, geo.joints, &geo.tool());
                        let w = objective::rotation_vector(&(rm * (r * mi).transpose())).norm();
                        ss += (w * self.meas.noise.orientation_weight()).powi(2);
                    }
                    (p - (r * pts[i] + t)).norm()
                }
                MeasuredValues::Radii(radii) => {
                    let pe = objective::encoder(x, m);
                    (pe - p).norm() - radii[i]
                }
            };
            ss += e * e;
        }
        Ok((ss, self.test[f].len()))
    }
}

/// RMS of the non-rigid part of the motion a fit on all the data gives the calibration points.
pub(super) fn shape_change(
    selection: &Selection,
    bounds: &BoundSettings,
    cv: &Cv<'_>,
) -> Result<f64, Error> {
    let mut fitted = cv.fit_on(cv.meas, selection, bounds, Settings::default())?;
    let moved = fitted.problem.points_at(&fitted.report.x);
    let before = fitted.problem.points_at(&vec![0.0; fitted.report.x.len()]);
    let t = fit_rigid(&before, &moved).map_err(|e| refuse(e.to_string()))?;
    let ss: f64 = before
        .iter()
        .zip(&moved)
        .map(|(b, m)| (m - t.apply(b)).norm_squared())
        .sum();
    Ok((ss / before.len().max(1) as f64).sqrt())
}

/// Parameters that a fit on all the data leaves on their bounds.
pub(super) fn held_at_bound(
    selection: &Selection,
    bounds: &BoundSettings,
    cv: &Cv<'_>,
) -> Result<Vec<ParamKind>, Error> {
    let fitted = cv.fit_on(cv.meas, selection, bounds, Settings::default())?;
    let at = fitted.bounds.at_bound(&fitted.report.x);
    Ok((0..selection.len())
        .filter(|&k| at[k])
        .map(|k| selection.kinds[k])
        .collect())
}

/// How many standard errors from zero a pose-dependent term must be to stay in the pruned
/// candidate (a two-sided test at about 5%).
pub const SIGNIFICANCE: f64 = 2.0;

/// `selection` fitted on all the data, less its pose-dependent terms whose estimates lie within
/// `SIGNIFICANCE` standard errors (Gauss-Newton, `sigma^2 (J^T J)^-1`) of zero; `None` when
/// nothing is dropped or no term is left.
pub(super) fn significant_part(
    selection: &Selection,
    bounds: &BoundSettings,
    cv: &Cv<'_>,
) -> Result<Option<Selection>, Error> {
    let mut fitted = cv.fit_on(cv.meas, selection, bounds, Settings::default())?;
    let x = fitted.report.x.clone();
    let dim = x.len();
    let (mut h, mut g) = (vec![0.0; dim * dim], vec![0.0; dim]);
    let cost = fitted.problem.normal(&x, &mut h, &mut g);
    cv.control.checkpoint()?;
    let dof = fitted.problem.residual_count().saturating_sub(dim).max(1);
    let sigma2 = 2.0 * cost / dof as f64;
    let Some(inv) = nalgebra::DMatrix::from_row_slice(dim, dim, &h)
        .cholesky()
        .map(|c| c.inverse())
    else {
        return Ok(None);
    };
    let keep: Vec<ParamKind> = (0..selection.len())
        .filter(|&k| {
            let se = (sigma2 * inv[(k, k)]).max(0.0).sqrt();
            !selection.kinds[k].is_nongeometric() || x[k].abs() > SIGNIFICANCE * se
        })
        .map(|k| selection.kinds[k])
        .collect();
    let changed = keep.len() < selection.len();
    Ok((changed && keep.iter().any(|k| k.is_nongeometric()))
        .then(|| Selection::new(keep, cv.robot.joints())))
}
