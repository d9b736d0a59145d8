//! The calibration objectives as least-squares problems with analytic Jacobians: the errors
//! `e` (and any extra variables) minimise `0.5 * sum r^2`; eq. 3.9's `y` is `2 cost / M`.
//!
//! - `pairs`: 3DCAL (eq. 3.9), `dl_ij = |p_i - p_j| - |m_i - m_j|` over the `N(N-1)/2` pairs,
//!   row `u_ij^T (J_i - J_j)`; the device frame never enters.
//! - `radial`: 1DCAL (eq. 3.11), `|p_e - p_i| - r_i` over `(e, p_e)`, row `[-u_i^T J_i, u_i^T]`.
//! - `positions`: `r_i = Rd p_i + dt - v_i` over the `N` points with the device frame's six
//!   variables (`Objective::Positions`), O(N) per evaluation instead of O(N^2).
//! - `orientation`: with 6D data, three more residuals per row with a measured tool frame,
//!   the rotation vector of the frame error, weighted against the positions by the stated noise.
//! - `measurements`: the data, its poses and targets. Repeated readings of one pose (equal joint
//!   rows) are one pose: their pairs, whose lengths are zero on both sides, are never residuals.
//! - `accumulate` (with `gram`): the normal equations `J^T J`, `J^T r` summed in blocks of rows
//!   (the Jacobian is never stored), in parallel over fixed tasks so the sums do not depend on
//!   the thread count.
//! - `covariance`: `(J^T B)(J^T B)^T`, how the measured points move the estimate.
//!
//! `Problem` holds one of the three residual kinds (`Residuals`), so a 1D problem cannot have a
//! device frame nor a 3D one an encoder.

use super::kinematics::{
    Frames, Geometry, ParamKind, frames_known, point_jacobian, rotation_jacobian, tool_rotation,
};
use super::params::Method;
use super::solve::Interrupt;
use nalgebra::{Matrix3, Vector3};
use std::sync::Arc;

mod accumulate;
mod covariance;
mod gram;
mod measurements;
mod orientation;
mod pairs;
mod positions;
mod radial;

pub use measurements::{MeasuredValues, Measurements, pose_ids};
pub use orientation::{DEFAULT_NOISE, Noise, rotation_vector};
pub use positions::{FRAME_NAMES, rotation_angles};
pub use radial::encoder;

use positions::FrameRef;

/// What a 3D fit compares: the paper's pair distances, or the points with the device frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Objective {
    /// Eq. (3.9): all pair distances, no frame (the dissertation's 3DCAL).
    #[default]
    Distances,
    /// The points themselves, with the measuring device's rigid frame estimated.
    Positions,
}

impl Objective {
    pub fn parse(s: &str) -> Option<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "distances" => Some(Objective::Distances),
            "positions" => Some(Objective::Positions),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Objective::Distances => "distances",
            Objective::Positions => "positions",
        }
    }
}

/// The residuals a problem sums, with what each kind alone needs.
#[derive(Debug, Clone)]
enum Residuals {
    /// 3D, eq. (3.9): the measured pair distances, cached while there are at most
    /// `pairs::CACHE_PAIRS` of them.
    Pairs { measured: Option<Arc<Vec<f64>>> },
    /// 3D, the points: the reference device frame the six frame variables correct, and whether
    /// `cost` uses the best rigid frame for the errors given, whatever the frame variables say
    /// (for global searches over the errors alone).
    Positions { frame: FrameRef, profile: bool },
    /// 1D, eq. (3.11): the encoder is the last three variables.
    Radial,
}

/// A least-squares calibration problem over the selected error parameters (and, for 1DCAL, the
/// encoder location appended as the last three variables, in absolute mm).
#[derive(Debug, Clone)]
pub struct Problem {
    nominal: Geometry,
    selection: Vec<usize>,
    /// Read-only data, shared by clones (Stage 1's starts): only the scratch below is per copy.
    meas: Arc<Measurements>,
    parallel: bool,
    work: Geometry,
    frames: Frames,
    pts: Vec<Vector3<f64>>,
    jac: Vec<f64>,
    /// 6D data: each row's model tool rotation and its `rotation_jacobian` (3 x m), taken by
    /// `forward` for the rows with a measured orientation (empty without 6D data).
    rots: Vec<Matrix3<f64>>,
    rjac: Vec<f64>,
    /// Each row's point (pose and target): pairs of one point are never residuals.
    point: Arc<Vec<usize>>,
    /// Each row's gravity torques on the nominal geometry (`joints` per row, N m): what the
    /// compliance scales, taken once.
    torques: Arc<Vec<f64>>,
    /// `meas.residual_count()`, taken once (the sums ask for it every evaluation).
    measured_residuals: usize,
    /// The last `normal` call: point, cost, `J^T J`, `J^T r`.
    last_normal: Option<Cached>,
    residuals: Residuals,
    /// A stop seen inside a pass (see `solve::Control::watch`): `sum` reads it every batch of
    /// tasks, `jt_b` and `jtb_gram` every point, and return a non-finite result when set.
    interrupt: Interrupt,
}

/// A memoised `normal` result: point, cost, `J^T J`, `J^T r`.
type Cached = (Vec<f64>, f64, Vec<f64>, Vec<f64>);

/// Residual statistics of one point in parameter space.
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualSummary {
    pub rms: f64,
    pub max_abs: f64,
    pub per_point: Vec<f64>,
}

/// Eq. (3.9)'s residuals on 3D data (with the measured distances cached), eq. (3.11)'s on 1D.
fn default_residuals(values: &MeasuredValues) -> Residuals {
    match values {
        MeasuredValues::Points(p) => Residuals::Pairs {
            measured: pairs::measured_distances(p),
        },
        MeasuredValues::Radii(_) => Residuals::Radial,
    }
}

impl Problem {
    /// `selection` holds geometry indices (see `ParamKind::index`).
    pub fn new(nominal: Geometry, selection: Vec<usize>, meas: Measurements) -> Self {
        let n = meas.points();
        let m = selection.len();
        let residuals = default_residuals(&meas.values);
        let point = Arc::new(meas.point_ids());
        let joints = nominal.joints;
        let six_d = meas.has_rotations();
        let mut torques = vec![0.0; n * joints];
        // Only a compliance reads them: one estimated, or one the nominal robot carries.
        let compliant = nominal.compliance().iter().any(|c| *c != 0.0)
            || selection
                .iter()
                .any(|&k| matches!(ParamKind::from_index(k, joints), ParamKind::Compliance(_)));
        if compliant {
            let mut scratch = Frames::with_joints(joints);
            for (i, t) in torques.chunks_exact_mut(joints.max(1)).enumerate().take(n) {
                nominal.torques_with(meas.q_row(i), &mut scratch, t);
            }
        }
        Problem {
            point,
            torques: Arc::new(torques),
            measured_residuals: meas.residual_count(),
            work: nominal.clone(),
            frames: Frames::with_joints(nominal.joints),
            nominal,
            selection,
            parallel: true,
            pts: vec![Vector3::zeros(); n],
            jac: vec![0.0; n * 3 * m],
            rots: vec![Matrix3::identity(); if six_d { n } else { 0 }],
            rjac: vec![0.0; if six_d { n * 3 * m } else { 0 }],
            last_normal: None,
            meas: Arc::new(meas),
            residuals,
            interrupt: Interrupt::default(),
        }
    }

    /// Passes over the data stop midway once `interrupt` is set (their result is then not
    /// finite, and the caller's `Control` reports why).
    pub fn with_interrupt(mut self, interrupt: Interrupt) -> Self {
        self.interrupt = interrupt;
        self
    }

    /// Switches a 3D problem to the positions objective, its frame referenced by a rigid fit of
    /// the measured points onto the nominal robot's (1D problems keep their radial objective).
    pub fn with_objective(mut self, objective: Objective) -> Self {
        if self.method() == Method::OneD || objective == self.objective() {
            return self;
        }
        self.last_normal = None;
        self.residuals = match objective {
            Objective::Positions => self.position_residuals_at_nominal(),
            Objective::Distances => default_residuals(&self.meas.values),
        };
        self
    }

    pub fn objective(&self) -> Objective {
        match self.residuals {
            Residuals::Positions { .. } => Objective::Positions,
            Residuals::Pairs { .. } | Residuals::Radial => Objective::Distances,
        }
    }

    /// Runs the residual sums on one thread (for callers that parallelise across problems).
    pub fn single_threaded(mut self) -> Self {
        self.parallel = false;
        self
    }

    pub fn method(&self) -> Method {
        self.meas.method()
    }

    pub fn measurements(&self) -> &Measurements {
        &self.meas
    }

    /// The measured points (empty for 1D data).
    fn measured_points(&self) -> &[Vector3<f64>] {
        match &self.meas.values {
            MeasuredValues::Points(p) => p,
            MeasuredValues::Radii(_) => &[],
        }
    }

    pub fn nominal(&self) -> &Geometry {
        &self.nominal
    }

    pub fn selection(&self) -> &[usize] {
        &self.selection
    }

    /// Number of variables: selected errors, plus the encoder for 1DCAL or the device frame for
    /// the positions objective.
    pub fn dim(&self) -> usize {
        self.selection.len()
            + match self.residuals {
                Residuals::Pairs { .. } => 0,
                Residuals::Positions { .. } => 6,
                Residuals::Radial => 3,
            }
    }

    /// Variables after the selected errors: encoder (1D), frame (positions), or none.
    pub fn extra_names(&self) -> Vec<&'static str> {
        match self.residuals {
            Residuals::Pairs { .. } => Vec::new(),
            Residuals::Positions { .. } => FRAME_NAMES.to_vec(),
            Residuals::Radial => vec!["encoder_x", "encoder_y", "encoder_z"],
        }
    }

    pub fn residual_count(&self) -> usize {
        match self.residuals {
            Residuals::Positions { .. } => 3 * (self.meas.points() + self.meas.rotation_count()),
            Residuals::Pairs { .. } | Residuals::Radial => self.measured_residuals,
        }
    }

    /// The geometry at error vector `x` (only the first `selection.len()` entries are read).
    pub fn geometry_at(&self, x: &[f64]) -> Geometry {
        let mut g = self.nominal.clone();
        for (k, &idx) in self.selection.iter().enumerate() {
            g.values[idx] += x[k];
        }
        g
    }

    fn set_geometry(&mut self, x: &[f64]) {
        self.work.values.copy_from_slice(&self.nominal.values);
        for (k, &idx) in self.selection.iter().enumerate() {
            self.work.values[idx] += x[k];
        }
    }

    /// Tool points (and their Jacobians when `with_jac`) of every configuration at `x`.
    fn forward(&mut self, x: &[f64], with_jac: bool) {
        self.set_geometry(x);
        let (m, n) = (self.selection.len(), self.work.joints);
        let errors = self.work.has_joint_errors();
        let tool = self.work.tool();
        for i in 0..self.meas.points() {
            let t = self.meas.target[i];
            let tau = &self.torques[i * n..(i + 1) * n];
            let q = self.meas.q_row(i);
            frames_known(&self.work, q, Some(tau), t, errors, &mut self.frames);
            self.pts[i] = self.frames.point;
            if with_jac {
                let jac = &mut self.jac[i * 3 * m..(i + 1) * 3 * m];
                point_jacobian(&self.frames, self.work.joints, &self.selection, jac);
            }
            if self.meas.rotation[i].is_some() {
                self.rots[i] = tool_rotation(&self.frames, n, &tool);
                if with_jac {
                    let jac = &mut self.rjac[i * 3 * m..(i + 1) * 3 * m];
                    rotation_jacobian(&self.frames, n, &tool, &self.selection, jac);
                }
            }
        }
    }

    /// Computed tool points at `x`, in the robot base frame.
    pub fn points_at(&mut self, x: &[f64]) -> Vec<Vector3<f64>> {
        self.forward(x, false);
        self.pts.clone()
    }

    /// `0.5 * sum r^2` at `x`.
    pub fn cost(&mut self, x: &[f64]) -> f64 {
        self.forward(x, false);
        if let Residuals::Positions { profile: true, .. } = self.residuals {
            return self.profiled_cost();
        }
        self.sum(x, None)
    }

    /// Signed residuals at `x`: every pair in order (0,1),(0,2).. for 3D, every point for 1D,
    /// each point's x, y, z for the positions objective (then, with 6D data, the weighted
    /// orientation residuals of the rows that have one).
    pub fn residuals(&mut self, x: &[f64]) -> Vec<f64> {
        self.forward(x, false);
        let mut out = Vec::with_capacity(self.residual_count());
        match &self.residuals {
            Residuals::Positions { frame, .. } => self.position_residuals(frame, x, &mut out),
            Residuals::Pairs { .. } => self.pair_residuals(&mut out),
            Residuals::Radial => self.radial_residuals(x, &mut out),
        }
        out
    }

    /// RMS and largest absolute residual, and each point's residual: the RMS of its pair
    /// residuals (3D), its radial residual (1D) or its distance (positions). One pass, no
    /// residual vector stored for the pairs.
    pub fn summary(&mut self, x: &[f64]) -> ResidualSummary {
        match self.residuals {
            Residuals::Positions { .. } => self.position_summary(x),
            Residuals::Pairs { .. } => self.pair_summary(x),
            Residuals::Radial => self.radial_summary(x),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::kinematics::{rot_x, rot_y, rot_z};
    use crate::calib::robots::find_preset;
    use crate::calib::solve::Control;

    #[test]
    fn an_interrupted_pass_returns_no_finite_result_and_is_not_remembered() {
        let x = vec![0.0; sample(Method::ThreeD).dim()];
        let (mut jtj, mut jtr) = (vec![0.0; x.len() * x.len()], vec![0.0; x.len()]);
        // A deadline already past: the interrupt is set before the first block of rows.
        let past = Control::new(None, Some(std::time::Instant::now()));
        past.watch(|c| {
            let mut p = sample(Method::ThreeD).with_interrupt(c.interrupt());
            assert!(p.cost(&x).is_nan());
            assert!(p.normal(&x, &mut jtj, &mut jtr).is_nan());
            assert!(p.last_normal.is_none(), "an interrupted pass was cached");
            assert!(p.jtb_gram(&x).is_none() && p.jt_b(&x).is_none());
        });
        // Outside a watch, or with a stop not yet due, the same passes are whole.
        let later = Control::new(
            None,
            Some(std::time::Instant::now() + std::time::Duration::from_secs(3600)),
        );
        later.watch(|c| {
            let mut p = sample(Method::ThreeD).with_interrupt(c.interrupt());
            assert!(p.normal(&x, &mut jtj, &mut jtr).is_finite());
            assert!(p.jtb_gram(&x).is_some());
        });
        let flag = std::sync::atomic::AtomicBool::new(true);
        Control::new(Some(&flag), None).watch(|c| {
            let mut p = sample(Method::ThreeD).with_interrupt(c.interrupt());
            // The watcher sees the cancel flag within its period.
            let t = std::time::Instant::now();
            while p.cost(&x).is_finite() {
                assert!(t.elapsed().as_secs() < 10, "the cancel was never seen");
                std::thread::yield_now();
            }
        });
    }

    fn sample(method: Method) -> Problem {
        let robot = find_preset("HP20D").unwrap();
        let geo = robot.geometry();
        let n = 9;
        let mut q = Vec::new();
        for i in 0..n {
            for j in 0..6 {
                q.push(((i * 7 + j * 3) % 11) as f64 * 0.2 - 1.0);
            }
        }
        let sel = vec![1, 7, 11, 15, 12, 24, 26];
        let mut truth = geo.clone();
        for (k, &s) in sel.iter().enumerate() {
            truth.values[s] += 0.01 * (k as f64 + 1.0);
        }
        let pts: Vec<f64> = (0..n)
            .flat_map(|i| {
                let p = crate::calib::kinematics::tool_point(&truth, &q[i * 6..i * 6 + 6]);
                [p.x, p.y, p.z]
            })
            .collect();
        let meas = match method {
            Method::ThreeD => Measurements::three_d(6, q, pts),
            Method::OneD => {
                let e = Vector3::new(900.0, -450.0, 100.0);
                let r = pts
                    .chunks(3)
                    .map(|c| (Vector3::new(c[0], c[1], c[2]) - e).norm())
                    .collect();
                Measurements::one_d(6, q, r)
            }
        };
        Problem::new(geo, sel, meas)
    }

    fn check_normal_equations(mut p: Problem, x: Vec<f64>) {
        let dim = p.dim();
        let mut jtj = vec![0.0; dim * dim];
        let mut jtr = vec![0.0; dim];
        let c0 = p.normal(&x, &mut jtj, &mut jtr);
        assert!((c0 - p.cost(&x)).abs() < 1e-12 * (1.0 + c0));
        for k in 0..dim {
            let h = 1e-6;
            let mut xp = x.clone();
            xp[k] += h;
            let mut xm = x.clone();
            xm[k] -= h;
            let fd = (p.cost(&xp) - p.cost(&xm)) / (2.0 * h);
            assert!(
                (fd - jtr[k]).abs() < 1e-5 * (1.0 + jtr[k].abs()),
                "gradient {k}: {fd} vs {}",
                jtr[k]
            );
        }
    }

    #[test]
    fn the_parallel_gram_matches_the_one_pass_gram() {
        let robot = find_preset("HP20D").unwrap();
        let mut spec = crate::calib::synth::SimSpec::new(Method::ThreeD, 260, 0.05, 3);
        spec.validation_points = 0;
        let s = crate::calib::synth::simulate(&robot, &spec).unwrap();
        let meas = Measurements::three_d(6, s.calibration.q, s.calibration.values);
        let sel = crate::calib::params::build_model(
            &robot,
            crate::calib::params::ModelKind::DhMinus,
            true,
        )
        .selection;
        let mut p = Problem::new(robot.geometry(), sel.indices.clone(), meas);
        let m = sel.len();
        assert!(
            p.parallel_for(12 * m * p.residual_count()),
            "the threaded path is tested"
        );
        let x: Vec<f64> = (0..m).map(|k| 1e-3 * (k as f64 - 3.0)).collect();
        let threaded = p.jtb_gram(&x).unwrap();
        let once = covariance::gram_once(&p.pair_pass()).unwrap();
        let scale = once.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (a, b) in threaded.iter().zip(&once) {
            assert!((a - b).abs() <= 1e-10 * scale, "{a} vs {b}");
        }
    }

    #[test]
    fn gradients_match_finite_differences_3d_and_1d() {
        check_normal_equations(sample(Method::ThreeD), vec![0.0; 7]);
        let mut x = vec![0.0; 10];
        x[7..].copy_from_slice(&[880.0, -460.0, 95.0]);
        check_normal_equations(sample(Method::OneD), x);
    }

    #[test]
    fn positions_gradient_matches_finite_differences() {
        let p = sample(Method::ThreeD).with_objective(Objective::Positions);
        assert_eq!(p.dim(), 13);
        let mut x = vec![0.003; 13];
        x[7..10].copy_from_slice(&[0.4, -0.2, 0.7]);
        x[10..].copy_from_slice(&[0.01, -0.02, 0.015]);
        check_normal_equations(p.clone(), x.clone());
        // The frame reported maps every measured point onto its model point up to the residual.
        let mut p = p;
        let (r, t) = p.frame_at(&x).unwrap();
        let pts = p.points_at(&x);
        let res = p.residuals(&x);
        let MeasuredValues::Points(m) = &p.measurements().values else {
            unreachable!()
        };
        for i in 0..pts.len() {
            let via_frame = (pts[i] - (r * m[i] + t)).norm();
            let direct = Vector3::new(res[3 * i], res[3 * i + 1], res[3 * i + 2]).norm();
            assert!(
                (via_frame - direct).abs() < 1e-9,
                "{i}: {via_frame} vs {direct}"
            );
        }
    }

    #[test]
    fn positions_recover_a_known_frame_exactly() {
        // Points measured in a device frame rotated and shifted from the base: the fit at the
        // true errors leaves nothing, and the frame found maps measured points onto the model.
        let mut p = sample(Method::ThreeD);
        let n = p.measurements().points();
        let mut truth = vec![0.0; 7];
        for (k, v) in truth.iter_mut().enumerate() {
            *v = 0.01 * (k as f64 + 1.0);
        }
        let base_pts = p.points_at(&truth);
        let r = rot_z(0.7) * rot_y(-0.3) * rot_x(0.2);
        let t = Vector3::new(1200.0, -300.0, 50.0);
        // measured m = R^T (p - t)  =>  p = R m + t
        let xyz: Vec<f64> = base_pts
            .iter()
            .flat_map(|q| {
                let m = r.transpose() * (q - t);
                [m.x, m.y, m.z]
            })
            .collect();
        let meas = Measurements::three_d(6, p.measurements().q.clone(), xyz);
        let mut pp = Problem::new(p.nominal().clone(), p.selection().to_vec(), meas)
            .with_objective(Objective::Positions);
        let mut x = truth.clone();
        x.extend_from_slice(&[0.0; 6]);
        let x = pp.reframe(&x);
        assert!(pp.cost(&x) < 1e-18 * n as f64, "cost {}", pp.cost(&x));
        let (rf, tf) = pp.frame_at(&x).unwrap();
        assert!((rf - r).norm() < 1e-9 && (tf - t).norm() < 1e-6);
        pp.set_profile_frame(true);
        assert!(
            pp.cost(
                &truth
                    .iter()
                    .copied()
                    .chain([5.0, 0., 0., 0.1, 0., 0.])
                    .collect::<Vec<_>>()
            ) < 1e-18 * n as f64
        );
    }

    #[test]
    fn repeated_readings_are_one_pose() {
        let q = vec![0.1, 0.2, 0.1, 0.2, 0.3, 0.4];
        let m = Measurements::three_d(2, q, vec![0.0; 9]);
        assert_eq!(m.pose, vec![0, 0, 1]);
        assert_eq!(m.distinct_poses(), 2);
        assert_eq!(m.residual_count(), 2);
    }
}
