//! The two calibration objectives as least-squares problems with analytic Jacobians.
//!
//! 3DCAL (eq. 3.9): residuals `dl_ij = |p_i - p_j| - |m_i - m_j|` over all `N(N-1)/2` pairs, so the
//! measuring device's frame never enters. Row of the Jacobian: `u_ij^T (J_i - J_j)` with
//! `u_ij = (p_i - p_j)/|p_i - p_j|` and `J_i = dp_i/de`.
//! 1DCAL (eq. 3.11): residuals `|p_e - p_i| - r_i` over the variables `(e, p_e)`; row
//! `[-u_i^T J_i, u_i^T]` with `u_i = (p_e - p_i)/|p_e - p_i|`.
//!
//! Positions (`Objective::Positions`): residuals over the `N` points with the measuring device's
//! rigid frame estimated as six extra variables. A closed-form rigid fit gives a reference frame,
//! `v_i = R0 m_i + t0` in base coordinates; the variables move the model points by a small rigid
//! motion, `r_i = Rd p_i + dt - v_i` with `Rd = Rz(rz) Ry(ry) Rx(rx)` (far from gimbal lock). The
//! motion acts on the model, so a rotation of the whole robot (theta1) or a lift (d1) is exactly
//! one of the frame's and the rank analysis sees the dependency. The frame reported maps measured
//! points into the base, `p = R m + t` with `R = Rd^T R0`, `t = Rd^T (t0 - dt)`. The cost is O(N)
//! per evaluation instead of O(N^2). Repeated readings of one pose (equal joint rows) are one pose: their pairs, whose
//! lengths are zero on both sides, are never residuals.
//!
//! The solver never sees the Jacobian itself: `normal` accumulates `J^T J` and `J^T r` in blocks
//! (a 12.5 M x p Jacobian is never stored), in parallel over fixed blocks of rows so the sums
//! do not depend on the thread count. Costs are `0.5 * sum r^2`; eq. 3.9's `y` is `2 cost / M`.

use super::kinematics::{
    Frames, Geometry, frames_into_target, point_jacobian, rot_x, rot_y, rot_z,
};
use super::rigid::fit_rigid;
use super::params::Method;
use super::solve::Interrupt;
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;
use std::sync::Arc;

mod gram;

/// Measured data in core units: joint angles in radians (without DH offsets), mm.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurements {
    pub joints: usize,
    /// Row-major `points x joints`.
    pub q: Vec<f64>,
    pub values: MeasuredValues,
    /// Each row's pose: rows with equal joint readings share one (repeated readings).
    pub pose: Vec<usize>,
    /// Each row's target (0-based: 0 is the tool point, `k` the extra target `k + 1`). Rows of
    /// one pose on different targets are different points.
    pub target: Vec<usize>,
}

/// Pose index of every row: rows whose joint readings are equal (to 1e-9 rad) share one, numbered
/// in order of first appearance.
pub fn pose_ids(joints: usize, q: &[f64]) -> Vec<usize> {
    let n = q.len() / joints.max(1);
    let key = |i: usize| -> Vec<i64> {
        q[i * joints..(i + 1) * joints]
            .iter()
            .map(|v| (v * 1e9).round() as i64)
            .collect()
    };
    let mut seen: std::collections::HashMap<Vec<i64>, usize> = std::collections::HashMap::new();
    (0..n)
        .map(|i| {
            let next = seen.len();
            *seen.entry(key(i)).or_insert(next)
        })
        .collect()
}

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

/// Names of the six frame variables (positions objective), in their order.
pub const FRAME_NAMES: [&str; 6] = [
    "frame_x", "frame_y", "frame_z", "frame_rx", "frame_ry", "frame_rz",
];

#[derive(Debug, Clone, PartialEq)]
pub enum MeasuredValues {
    Points(Vec<Vector3<f64>>),
    Radii(Vec<f64>),
}

impl Measurements {
    pub fn three_d(joints: usize, q: Vec<f64>, xyz: Vec<f64>) -> Self {
        let pts = xyz
            .chunks_exact(3)
            .map(|c| Vector3::new(c[0], c[1], c[2]))
            .collect();
        let pose = pose_ids(joints, &q);
        let target = vec![0; pose.len()];
        Measurements {
            joints,
            q,
            values: MeasuredValues::Points(pts),
            pose,
            target,
        }
    }

    /// Sets each row's target (see `target`); `target.len()` must equal the rows.
    pub fn with_targets(mut self, target: Vec<usize>) -> Self {
        debug_assert_eq!(target.len(), self.points());
        self.target = target;
        self
    }

    /// Number of targets the rows use (1 + the largest target index).
    pub fn targets(&self) -> usize {
        self.target.iter().copied().max().map_or(1, |t| t + 1)
    }

    /// The point of every row: rows of one pose on one target share one (repeated readings),
    /// numbered in order of first appearance.
    pub fn point_ids(&self) -> Vec<usize> {
        let mut seen: std::collections::HashMap<(usize, usize), usize> =
            std::collections::HashMap::new();
        self.pose
            .iter()
            .zip(&self.target)
            .map(|(&p, &t)| {
                let next = seen.len();
                *seen.entry((p, t)).or_insert(next)
            })
            .collect()
    }

    pub fn one_d(joints: usize, q: Vec<f64>, r: Vec<f64>) -> Self {
        let pose = pose_ids(joints, &q);
        let target = vec![0; pose.len()];
        Measurements {
            joints,
            q,
            values: MeasuredValues::Radii(r),
            pose,
            target,
        }
    }

    pub fn points(&self) -> usize {
        self.q.len() / self.joints
    }

    pub fn method(&self) -> Method {
        match self.values {
            MeasuredValues::Points(_) => Method::ThreeD,
            MeasuredValues::Radii(_) => Method::OneD,
        }
    }

    pub fn q_row(&self, i: usize) -> &[f64] {
        &self.q[i * self.joints..(i + 1) * self.joints]
    }

    /// Number of distinct poses (repeated readings counted once).
    pub fn distinct_poses(&self) -> usize {
        self.pose.iter().copied().max().map_or(0, |m| m + 1)
    }

    /// Pairs of rows that are readings of one point, one pose on one target (never residuals).
    pub fn same_pose_pairs(&self) -> usize {
        let ids = self.point_ids();
        let mut count = vec![0usize; ids.iter().copied().max().map_or(0, |m| m + 1)];
        for &p in &ids {
            count[p] += 1;
        }
        count.iter().map(|c| c * c.saturating_sub(1) / 2).sum()
    }

    /// Number of pair-distance residuals (3D) or radial residuals (1D).
    pub fn residual_count(&self) -> usize {
        let n = self.points();
        match self.values {
            MeasuredValues::Points(_) => n * n.saturating_sub(1) / 2 - self.same_pose_pairs(),
            MeasuredValues::Radii(_) => n,
        }
    }

    /// The rows `rows` (in that order) as a dataset of their own.
    pub fn subset(&self, rows: &[usize]) -> Measurements {
        let j = self.joints;
        let q: Vec<f64> = rows
            .iter()
            .flat_map(|&i| self.q[i * j..(i + 1) * j].iter().copied())
            .collect();
        let target = rows.iter().map(|&i| self.target[i]).collect();
        match &self.values {
            MeasuredValues::Points(p) => {
                let xyz = rows
                    .iter()
                    .flat_map(|&i| [p[i].x, p[i].y, p[i].z])
                    .collect();
                Measurements::three_d(j, q, xyz)
            }
            MeasuredValues::Radii(r) => {
                Measurements::one_d(j, q, rows.iter().map(|&i| r[i]).collect())
            }
        }
        .with_targets(target)
    }
}

/// The measured pair distances, cached while there are at most `CACHE_PAIRS` of them (3D only).
fn measured_distances(values: &MeasuredValues) -> Option<Arc<Vec<f64>>> {
    let MeasuredValues::Points(p) = values else {
        return None;
    };
    let n = p.len();
    if n * n.saturating_sub(1) / 2 > CACHE_PAIRS {
        return None;
    }
    let mut d = Vec::with_capacity(n * n.saturating_sub(1) / 2);
    for i in 0..n {
        for j in i + 1..n {
            d.push((p[i] - p[j]).norm());
        }
    }
    Some(Arc::new(d))
}

/// The reference frame of the positions objective: `R0`, `t0`, and `v_i = R0 m_i + t0`.
#[derive(Debug, Clone)]
struct FrameRef {
    r0: Matrix3<f64>,
    t0: Vector3<f64>,
    v: Vec<Vector3<f64>>,
}

/// `Rz(rz) Ry(ry) Rx(rx)`.
fn small_rotation(a: &[f64]) -> Matrix3<f64> {
    rot_z(a[2]) * rot_y(a[1]) * rot_x(a[0])
}

/// Angles `(rx, ry, rz)` with `R = Rz(rz) Ry(ry) Rx(rx)`.
pub fn rotation_angles(r: &Matrix3<f64>) -> [f64; 3] {
    let ry = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    [r[(2, 1)].atan2(r[(2, 2)]), ry, r[(1, 0)].atan2(r[(0, 0)])]
}

/// Rows handled per flush of the gathered Jacobian block.
const BLOCK_ROWS: usize = 128;
/// Residual rows per parallel work unit (fixed, so sums are thread-count independent).
const ROWS_PER_TASK: usize = 1 << 11;
/// Fixed number of chunks for the parallel one-off passes (statistics, covariance).
const PARALLEL_CHUNKS: usize = 8;
/// Largest pair count whose measured distances are cached (32 MB).
const CACHE_PAIRS: usize = 1 << 22;
/// Tasks whose partial sums are held at once (see `Problem::sum`).
const TASK_BATCH: usize = 64;
/// Least work (multiply-adds, roughly) of one pass that is spread over threads: below it a pass
/// takes well under a millisecond on one core, less than waking other threads can save (and the
/// thread pool is not even started). The tasks are the same either way, so are the sums.
const PARALLEL_MIN_WORK: usize = 1 << 22;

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
    measured_dist: Option<Arc<Vec<f64>>>,
    /// Each row's point (pose and target): pairs of one point are never residuals.
    point: Arc<Vec<usize>>,
    /// `meas.residual_count()`, taken once (the sums ask for it every evaluation).
    measured_residuals: usize,
    /// The last `normal` call: point, cost, `J^T J`, `J^T r`.
    last_normal: Option<Cached>,
    objective: Objective,
    /// Positions objective: the reference device frame the six frame variables correct.
    frame: Option<FrameRef>,
    /// Positions objective: `cost` uses the best rigid frame for the errors given, whatever
    /// the frame variables say (for global searches over the errors alone).
    profile_frame: bool,
    /// A stop seen inside a pass (see `solve::Control::watch`): `sum` reads it every batch of
    /// tasks, `jt_b` and `jtb_gram` every point, and return a non-finite result when set.
    interrupt: Interrupt,
}

/// A memoised `normal` result: point, cost, `J^T J`, `J^T r`.
type Cached = (Vec<f64>, f64, Vec<f64>, Vec<f64>);

/// Partial sums of one block of residual rows.
#[derive(Clone)]
struct Partial {
    cost: f64,
    jtj: Vec<f64>,
    jtr: Vec<f64>,
}

impl Partial {
    fn new(dim: usize) -> Self {
        Partial {
            cost: 0.0,
            jtj: vec![0.0; dim * dim],
            jtr: vec![0.0; dim],
        }
    }
}

/// Gathered rows of `[J r]`, row by row (row `k` at `g[k * (dim + 1)..]`: `dim` Jacobian
/// entries, then the residual), and the running `[J r]^T [J r]` of the rows flushed so far.
struct Gather {
    dim: usize,
    rows: usize,
    g: Vec<f64>,
    /// `(dim + 1)^2`, column-major: `J^T J`, with `J^T r` as its last column.
    acc: Vec<f64>,
}

impl Gather {
    fn new(dim: usize) -> Self {
        Gather {
            dim,
            rows: 0,
            g: vec![0.0; (dim + 1) * BLOCK_ROWS],
            acc: vec![0.0; (dim + 1) * (dim + 1)],
        }
    }

    /// Gathered row `row`: `dim` Jacobian entries, then the residual.
    #[inline(always)]
    fn row(&mut self, row: usize) -> &mut [f64] {
        let w = self.dim + 1;
        &mut self.g[row * w..(row + 1) * w]
    }

    /// Counts `k` more gathered rows, flushing when another `k` would not fit.
    #[inline(always)]
    fn advance(&mut self, k: usize) {
        self.rows += k;
        if self.rows + k > BLOCK_ROWS {
            self.flush();
        }
    }

    /// Folds the gathered rows into the running sums.
    fn flush(&mut self) {
        gram::add_gram(
            &self.g,
            self.dim + 1,
            self.rows,
            self.dim + 1,
            &mut self.acc,
        );
        self.rows = 0;
    }

    /// Flushes, then writes the sums as `out`'s `J^T J` (upper triangle) and `J^T r`.
    fn finish(&mut self, out: &mut Partial) {
        self.flush();
        let (m, n) = (self.dim, self.dim + 1);
        for a in 0..m {
            for c in a..m {
                out.jtj[a * m + c] = self.acc[c * n + a];
            }
            out.jtr[a] = self.acc[m * n + a];
        }
    }
}

/// `out = u^T (J_i - J_j)` for row-major 3 x m point Jacobians (slices re-cut to `m` so the
/// loop runs without bounds checks).
#[inline(always)]
fn diff_row(ji: &[f64], jj: &[f64], u: &Vector3<f64>, out: &mut [f64]) {
    let m = out.len();
    let (i0, i1, i2) = (&ji[..m], &ji[m..2 * m], &ji[2 * m..3 * m]);
    let (j0, j1, j2) = (&jj[..m], &jj[m..2 * m], &jj[2 * m..3 * m]);
    let (ux, uy, uz) = (u.x, u.y, u.z);
    for c in 0..m {
        out[c] = ux * (i0[c] - j0[c]) + uy * (i1[c] - j1[c]) + uz * (i2[c] - j2[c]);
    }
}

impl Problem {
    /// `selection` holds geometry indices (see `ParamKind::index`).
    pub fn new(nominal: Geometry, selection: Vec<usize>, meas: Measurements) -> Self {
        let n = meas.points();
        let m = selection.len();
        let measured_dist = measured_distances(&meas.values);
        let point = Arc::new(meas.point_ids());
        Problem {
            point,
            measured_residuals: meas.residual_count(),
            work: nominal.clone(),
            frames: Frames::with_joints(nominal.joints),
            nominal,
            selection,
            parallel: true,
            pts: vec![Vector3::zeros(); n],
            jac: vec![0.0; n * 3 * m],
            measured_dist,
            last_normal: None,
            meas: Arc::new(meas),
            objective: Objective::Distances,
            frame: None,
            profile_frame: false,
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
        if self.method() == Method::OneD || objective == self.objective {
            return self;
        }
        self.objective = objective;
        self.last_normal = None;
        match objective {
            Objective::Positions => {
                self.measured_dist = None;
                let x = vec![0.0; self.dim_for(Objective::Positions)];
                self.reframe(&x);
            }
            Objective::Distances => {
                self.frame = None;
                self.profile_frame = false;
                self.measured_dist = measured_distances(&self.meas.values);
            }
        }
        self
    }

    pub fn objective(&self) -> Objective {
        if self.method() == Method::OneD {
            Objective::Distances
        } else {
            self.objective
        }
    }

    /// Positions objective: let `cost` take the best rigid frame for the given errors.
    pub fn set_profile_frame(&mut self, on: bool) {
        self.profile_frame = on && self.frame.is_some();
    }

    /// Positions objective: re-references the frame at the best rigid fit for the errors in `x`
    /// (with the frame variables of `x` applied first) and returns `x` with them zeroed.
    pub fn reframe(&mut self, x: &[f64]) -> Vec<f64> {
        let mut out = x.to_vec();
        if self.method() != Method::ThreeD {
            return out;
        }
        let m = self.selection.len();
        self.forward(x, false);
        let MeasuredValues::Points(meas) = &self.meas.values else {
            return out;
        };
        let fit = fit_rigid(meas, &self.pts).ok();
        let (r0, t0) = match fit {
            Some(t) => (t.rotation_matrix(), t.translation_vector()),
            None => match self.frame_at(x) {
                Some(f) => f,
                None => (Matrix3::identity(), Vector3::zeros()),
            },
        };
        let v = meas.iter().map(|m| r0 * m + t0).collect();
        self.frame = Some(FrameRef { r0, t0, v });
        self.last_normal = None;
        for v in out.iter_mut().skip(m) {
            *v = 0.0;
        }
        out
    }

    /// Positions objective: the device frame `(R, t)` at `x`, mapping measured points to the
    /// robot's base frame.
    pub fn frame_at(&self, x: &[f64]) -> Option<(Matrix3<f64>, Vector3<f64>)> {
        let f = self.frame.as_ref()?;
        let m = self.selection.len();
        let rdt = small_rotation(&x[m + 3..m + 6]).transpose();
        let dt = Vector3::new(x[m], x[m + 1], x[m + 2]);
        Some((rdt * f.r0, rdt * (f.t0 - dt)))
    }

    /// Whether a pass of about `work` multiply-adds is spread over threads.
    fn parallel_for(&self, work: usize) -> bool {
        self.parallel && work >= PARALLEL_MIN_WORK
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

    pub fn nominal(&self) -> &Geometry {
        &self.nominal
    }

    pub fn selection(&self) -> &[usize] {
        &self.selection
    }

    /// Number of variables: selected errors, plus the encoder for 1DCAL or the device frame for
    /// the positions objective.
    pub fn dim(&self) -> usize {
        self.dim_for(self.objective())
    }

    fn dim_for(&self, objective: Objective) -> usize {
        self.selection.len()
            + match (self.method(), objective) {
                (Method::OneD, _) => 3,
                (Method::ThreeD, Objective::Positions) => 6,
                (Method::ThreeD, Objective::Distances) => 0,
            }
    }

    /// Variables after the selected errors: encoder (1D), frame (positions), or none.
    pub fn extra_names(&self) -> Vec<&'static str> {
        match (self.method(), self.objective()) {
            (Method::OneD, _) => vec!["encoder_x", "encoder_y", "encoder_z"],
            (Method::ThreeD, Objective::Positions) => FRAME_NAMES.to_vec(),
            (Method::ThreeD, Objective::Distances) => Vec::new(),
        }
    }

    pub fn residual_count(&self) -> usize {
        match self.objective() {
            Objective::Positions => 3 * self.meas.points(),
            Objective::Distances => self.measured_residuals,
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
        let m = self.selection.len();
        for i in 0..self.meas.points() {
            let t = self.meas.target[i];
            frames_into_target(&self.work, self.meas.q_row(i), t, &mut self.frames);
            self.pts[i] = self.frames.point;
            if with_jac {
                let jac = &mut self.jac[i * 3 * m..(i + 1) * 3 * m];
                point_jacobian(&self.frames, self.work.joints, &self.selection, jac);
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
        if self.profile_frame {
            return self.profiled_cost();
        }
        self.sum(x, None)
    }

    /// Positions cost with the best rigid frame for the current points.
    fn profiled_cost(&self) -> f64 {
        let MeasuredValues::Points(meas) = &self.meas.values else {
            return f64::NAN;
        };
        match fit_rigid(meas, &self.pts) {
            Ok(t) => {
                let (r, tv) = (t.rotation_matrix(), t.translation_vector());
                0.5 * meas
                    .iter()
                    .zip(&self.pts)
                    .map(|(m, p)| (p - (r * m + tv)).norm_squared())
                    .sum::<f64>()
            }
            Err(_) => f64::NAN,
        }
    }

    /// Cost at `x`, and `J^T J` (row-major, dim x dim, full) and `J^T r` written into the buffers.
    /// The last result is kept, so asking again at the same point costs nothing.
    pub fn normal(&mut self, x: &[f64], jtj: &mut [f64], jtr: &mut [f64]) -> f64 {
        if let Some((cx, cost, h, g)) = &self.last_normal
            && cx.as_slice() == x
        {
            jtj.copy_from_slice(h);
            jtr.copy_from_slice(g);
            return *cost;
        }
        self.forward(x, true);
        let dim = self.dim();
        let mut acc = Partial::new(dim);
        let cost = self.sum(x, Some(&mut acc));
        for a in 0..dim {
            for c in 0..dim {
                jtj[a * dim + c] = if c >= a {
                    acc.jtj[a * dim + c]
                } else {
                    acc.jtj[c * dim + a]
                };
            }
        }
        jtr.copy_from_slice(&acc.jtr);
        if cost.is_finite() {
            self.last_normal = Some((x.to_vec(), cost, jtj.to_vec(), jtr.to_vec()));
        }
        cost
    }

    /// Signed residuals at `x`: every pair in order (0,1),(0,2).. for 3D, every point for 1D.
    pub fn residuals(&mut self, x: &[f64]) -> Vec<f64> {
        self.forward(x, false);
        let n = self.meas.points();
        let mut out = Vec::with_capacity(self.residual_count());
        if let Some(f) = self.frame.as_ref()
            && self.objective() == Objective::Positions
        {
            let m = self.selection.len();
            let rd = small_rotation(&x[m + 3..m + 6]);
            let dt = Vector3::new(x[m], x[m + 1], x[m + 2]);
            for i in 0..n {
                let d = rd * self.pts[i] + dt - f.v[i];
                out.extend_from_slice(&[d.x, d.y, d.z]);
            }
            return out;
        }
        let pose = &self.point;
        match &self.meas.values {
            MeasuredValues::Points(p) => {
                for i in 0..n {
                    for j in i + 1..n {
                        if pose[i] == pose[j] {
                            continue;
                        }
                        out.push((self.pts[i] - self.pts[j]).norm() - (p[i] - p[j]).norm());
                    }
                }
            }
            MeasuredValues::Radii(r) => {
                let pe = encoder(x, self.selection.len());
                for i in 0..n {
                    out.push((pe - self.pts[i]).norm() - r[i]);
                }
            }
        }
        out
    }

    /// RMS and largest absolute residual, and each point's residual: the RMS of its pair
    /// residuals (3D) or its radial residual (1D). One pass, no residual vector stored.
    pub fn summary(&mut self, x: &[f64]) -> ResidualSummary {
        let n = self.meas.points();
        let count = self.residual_count().max(1) as f64;
        if self.objective() == Objective::Positions {
            let r = self.residuals(x);
            let per_point: Vec<f64> = r
                .chunks_exact(3)
                .map(|c| (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt())
                .collect();
            let ss: f64 = per_point.iter().map(|v| v * v).sum();
            return ResidualSummary {
                rms: (ss / n.max(1) as f64).sqrt(),
                max_abs: per_point.iter().fold(0.0, |m, v| m.max(*v)),
                per_point,
            };
        }
        if self.method() == Method::OneD {
            let r = self.residuals(x);
            let ss: f64 = r.iter().map(|v| v * v).sum();
            return ResidualSummary {
                rms: (ss / count).sqrt(),
                max_abs: r.iter().fold(0.0, |m, v| m.max(v.abs())),
                per_point: r,
            };
        }
        self.forward(x, false);
        let MeasuredValues::Points(p) = &self.meas.values else {
            unreachable!("3D data holds points")
        };
        let pts = &self.pts;
        let pose = &self.point;
        let run = |&(lo, hi): &(usize, usize)| {
            let (mut sq, mut max) = (vec![0.0; n], 0.0f64);
            for i in lo..hi {
                for j in i + 1..n {
                    if pose[i] == pose[j] {
                        continue;
                    }
                    let r = (pts[i] - pts[j]).norm() - (p[i] - p[j]).norm();
                    sq[i] += r * r;
                    sq[j] += r * r;
                    max = max.max(r.abs());
                }
            }
            (sq, max)
        };
        let chunks = self.chunks(PARALLEL_CHUNKS);
        let parts: Vec<(Vec<f64>, f64)> = if self.parallel_for(8 * self.residual_count()) {
            chunks.par_iter().map(run).collect()
        } else {
            chunks.iter().map(run).collect()
        };
        let mut sq = vec![0.0; n];
        let mut max_abs = 0.0f64;
        for (s, m) in parts {
            sq.iter_mut().zip(s).for_each(|(a, b)| *a += b);
            max_abs = max_abs.max(m);
        }
        let total: f64 = sq.iter().sum::<f64>() / 2.0;
        let mut repeats = vec![0usize; pose.iter().copied().max().map_or(0, |m| m + 1)];
        for &q in pose.iter() {
            repeats[q] += 1;
        }
        ResidualSummary {
            rms: (total / count).sqrt(),
            max_abs,
            per_point: sq
                .iter()
                .enumerate()
                .map(|(i, s)| (s / (n - repeats[pose[i]]).max(1) as f64).sqrt())
                .collect(),
        }
    }

    /// `parts` ranges of the outer index with about equal pair counts (fixed, so sums taken
    /// over them in order do not depend on the thread count).
    fn chunks(&self, parts: usize) -> Vec<(usize, usize)> {
        let n = self.meas.points();
        let total = n * n.saturating_sub(1) / 2;
        let target = total.div_ceil(parts.max(1)).max(1);
        let mut out = Vec::new();
        let (mut start, mut rows) = (0, 0);
        for i in 0..n {
            rows += n - 1 - i;
            if rows >= target {
                out.push((start, i + 1));
                start = i + 1;
                rows = 0;
            }
        }
        if start < n {
            out.push((start, n));
        }
        out
    }

    /// Sums cost (and normal equations when `acc` is given) over all residual rows.
    fn sum(&self, x: &[f64], acc: Option<&mut Partial>) -> f64 {
        let tasks = self.tasks();
        let with_jac = acc.is_some();
        let dim = self.dim();
        let run = |t: &(usize, usize)| {
            let mut part = Partial::new(if with_jac { dim } else { 0 });
            self.sum_rows(x, t.0, t.1, with_jac, &mut part);
            part
        };
        // Tasks run a batch at a time and their partial sums are added in task order: the
        // result does not depend on the thread count, and at most `TASK_BATCH` partials
        // (dim x dim each) are held at once, however many rows there are.
        let mut cost = 0.0;
        let mut acc = acc;
        let per_row = if with_jac { dim * dim / 2 + 3 * dim } else { 8 };
        let parallel = self.parallel_for(per_row * self.residual_count());
        for batch in tasks.chunks(TASK_BATCH) {
            if self.interrupt.is_set() {
                return f64::NAN;
            }
            let parts: Vec<Partial> = if parallel && batch.len() > 1 {
                batch.par_iter().map(run).collect()
            } else {
                batch.iter().map(run).collect()
            };
            for p in &parts {
                cost += p.cost;
                if let Some(acc) = acc.as_deref_mut() {
                    for (a, b) in acc.jtj.iter_mut().zip(&p.jtj) {
                        *a += b;
                    }
                    for (a, b) in acc.jtr.iter_mut().zip(&p.jtr) {
                        *a += b;
                    }
                }
            }
        }
        if let Some(acc) = acc {
            acc.cost = cost;
        }
        cost
    }

    /// Splits the rows into fixed tasks of about `ROWS_PER_TASK` pairs.
    fn tasks(&self) -> Vec<(usize, usize)> {
        let n = self.meas.points();
        match (&self.meas.values, self.objective()) {
            (MeasuredValues::Radii(_), _) => vec![(0, n)],
            (MeasuredValues::Points(_), Objective::Positions) => {
                let per = (ROWS_PER_TASK / 3).max(1);
                (0..n.div_ceil(per))
                    .map(|k| (k * per, ((k + 1) * per).min(n)))
                    .collect()
            }
            (MeasuredValues::Points(_), Objective::Distances) => {
                self.chunks(self.residual_count().div_ceil(ROWS_PER_TASK))
            }
        }
    }

    fn sum_rows(&self, x: &[f64], lo: usize, hi: usize, with_jac: bool, out: &mut Partial) {
        let m = self.selection.len();
        let dim = self.dim();
        let n = self.meas.points();
        let mut gather = if with_jac {
            Some(Gather::new(dim))
        } else {
            None
        };
        let mut cost = 0.0;
        let pose = &self.point;
        match &self.meas.values {
            MeasuredValues::Points(_) if self.objective() == Objective::Positions => {
                let f = self
                    .frame
                    .as_ref()
                    .expect("positions objective has a frame");
                let a = &x[m + 3..m + 6];
                let (rx, ry, rz) = (rot_x(a[0]), rot_y(a[1]), rot_z(a[2]));
                let (rzy, rd) = (rz * ry, rz * ry * rx);
                let dt = Vector3::new(x[m], x[m + 1], x[m + 2]);
                for i in lo..hi {
                    let p1 = rx * self.pts[i];
                    let p2 = ry * p1;
                    let p3 = rz * p2;
                    let r = p3 + dt - f.v[i];
                    cost += r.norm_squared();
                    if let Some(g) = gather.as_mut() {
                        // d(Rd p)/d(rx, ry, rz), and Rd times each error column of dp/de.
                        let dr = [
                            rzy * Vector3::x().cross(&p1),
                            rz * Vector3::y().cross(&p2),
                            Vector3::z().cross(&p3),
                        ];
                        let ji = &self.jac[i * 3 * m..(i + 1) * 3 * m];
                        let row0 = g.rows;
                        for k in 0..3 {
                            let row = g.row(row0 + k);
                            let (r0, r1, r2) = (rd[(k, 0)], rd[(k, 1)], rd[(k, 2)]);
                            for c in 0..m {
                                row[c] = r0 * ji[c] + r1 * ji[m + c] + r2 * ji[2 * m + c];
                            }
                            for c in 0..3 {
                                row[m + c] = if c == k { 1.0 } else { 0.0 };
                                row[m + 3 + c] = dr[c][k];
                            }
                            row[m + 6] = r[k];
                        }
                        g.advance(3);
                    }
                }
            }
            MeasuredValues::Points(meas) => {
                for i in lo..hi {
                    let base = i * n - i * (i + 1) / 2;
                    let ji = &self.jac[i * 3 * m..(i + 1) * 3 * m];
                    for j in i + 1..n {
                        if pose[i] == pose[j] {
                            continue;
                        }
                        let d = self.pts[i] - self.pts[j];
                        let l = d.norm();
                        let target = match &self.measured_dist {
                            Some(md) => md[base + j - i - 1],
                            None => (meas[i] - meas[j]).norm(),
                        };
                        let r = l - target;
                        cost += r * r;
                        if let Some(g) = gather.as_mut() {
                            let u = if l > 0.0 { d / l } else { Vector3::zeros() };
                            let jj = &self.jac[j * 3 * m..(j + 1) * 3 * m];
                            let row = g.row(g.rows);
                            diff_row(ji, jj, &u, &mut row[..m]);
                            row[m] = r;
                            g.advance(1);
                        }
                    }
                }
            }
            MeasuredValues::Radii(radii) => {
                let pe = encoder(x, m);
                for i in lo..hi {
                    let d = pe - self.pts[i];
                    let l = d.norm();
                    let r = l - radii[i];
                    cost += r * r;
                    if let Some(g) = gather.as_mut() {
                        let u = if l > 0.0 { d / l } else { Vector3::zeros() };
                        let ji = &self.jac[i * 3 * m..(i + 1) * 3 * m];
                        let row = g.row(g.rows);
                        for c in 0..m {
                            row[c] = -(u.x * ji[c] + u.y * ji[m + c] + u.z * ji[2 * m + c]);
                        }
                        for k in 0..3 {
                            row[m + k] = u[k];
                        }
                        row[m + 3] = r;
                        g.advance(1);
                    }
                }
            }
        }
        if let Some(g) = gather.as_mut() {
            g.finish(out);
        }
        out.cost = 0.5 * cost;
    }

    /// For 3DCAL: `J^T B`, where `B = d(measured distances)/d(measured points)`, dim x 3N
    /// (row-major): the reference `jtb_gram` is tested against (the covariance uses that).
    #[cfg(test)]
    pub fn jt_b(&mut self, x: &[f64]) -> Option<Vec<f64>> {
        if self.objective() == Objective::Positions {
            return None;
        }
        self.forward(x, true);
        let MeasuredValues::Points(meas) = &self.meas.values else {
            return None;
        };
        let pose = &self.point;
        let n = self.meas.points();
        let m = self.selection.len();
        let (pts, jac, stop) = (&self.pts, &self.jac, &self.interrupt);
        let run = |&r: &(usize, usize)| pair_blocks(pts, jac, meas, pose, m, r, stop);
        let chunks = self.chunks(PARALLEL_CHUNKS);
        let parts: Vec<Vec<f64>> = if self.parallel_for(6 * m * self.residual_count()) {
            chunks.par_iter().map(run).collect()
        } else {
            chunks.iter().map(run).collect()
        };
        if self.interrupt.is_set() {
            return None;
        }
        // Parts hold per-point blocks (point, parameter, axis); return parameter rows.
        let mut total = vec![0.0; m * 3 * n];
        for p in parts {
            for i in 0..n {
                for c in 0..m {
                    for k in 0..3 {
                        total[c * 3 * n + 3 * i + k] += p[i * 3 * m + 3 * c + k];
                    }
                }
            }
        }
        Some(total)
    }

    /// For 3DCAL: `(J^T B)(J^T B)^T` (dim x dim, row-major) without forming `J^T B`: point
    /// `i`'s block of columns, `sum_j (u_ij^T (J_i - J_j)) um_ij^T` (`um` the measured unit
    /// vector), is built and folded in one point at a time, so the memory is O(dim^2) per
    /// chunk of points instead of O(dim N). Each pair is visited from both ends (twice the
    /// work of `jt_b`, none of its dim x 3N buffers).
    pub fn jtb_gram(&mut self, x: &[f64]) -> Option<Vec<f64>> {
        if self.objective() == Objective::Positions {
            return None;
        }
        self.forward(x, true);
        let MeasuredValues::Points(meas) = &self.meas.values else {
            return None;
        };
        let pose = &self.point;
        let n = self.meas.points();
        let m = self.selection.len();
        let (pts, jac, stop) = (&self.pts, &self.jac, &self.interrupt);
        if !self.parallel_for(12 * m * self.residual_count()) {
            return gram_once(pts, jac, meas, pose, m, stop);
        }
        let run = |&(lo, hi): &(usize, usize)| {
            let mut c = vec![0.0; m * m];
            let mut g = vec![0.0; m];
            let mut b = vec![0.0; 3 * m];
            for i in lo..hi {
                if stop.is_set() {
                    break;
                }
                let ji = &jac[i * 3 * m..(i + 1) * 3 * m];
                b.iter_mut().for_each(|v| *v = 0.0);
                for j in 0..n {
                    if pose[i] == pose[j] {
                        continue;
                    }
                    let d = pts[i] - pts[j];
                    let l = d.norm();
                    let u = if l > 0.0 { d / l } else { Vector3::zeros() };
                    let jj = &jac[j * 3 * m..(j + 1) * 3 * m];
                    diff_row(ji, jj, &u, &mut g);
                    let dm = meas[i] - meas[j];
                    let lm = dm.norm();
                    let um = if lm > 0.0 { dm / lm } else { Vector3::zeros() };
                    for (k, &gk) in g.iter().enumerate() {
                        b[3 * k] += gk * um.x;
                        b[3 * k + 1] += gk * um.y;
                        b[3 * k + 2] += gk * um.z;
                    }
                }
                for a in 0..m {
                    let ba = &b[3 * a..3 * a + 3];
                    for e in a..m {
                        let be = &b[3 * e..3 * e + 3];
                        c[a * m + e] += ba[0] * be[0] + ba[1] * be[1] + ba[2] * be[2];
                    }
                }
            }
            c
        };
        let per = n.div_ceil(PARALLEL_CHUNKS).max(1);
        let chunks: Vec<(usize, usize)> = (0..n.div_ceil(per))
            .map(|k| (k * per, ((k + 1) * per).min(n)))
            .collect();
        let parts: Vec<Vec<f64>> = if self.parallel_for(12 * m * self.residual_count()) {
            chunks.par_iter().map(run).collect()
        } else {
            chunks.iter().map(run).collect()
        };
        if self.interrupt.is_set() {
            return None;
        }
        let mut total = vec![0.0; m * m];
        for p in parts {
            total.iter_mut().zip(p).for_each(|(t, v)| *t += v);
        }
        for a in 0..m {
            for e in 0..a {
                total[a * m + e] = total[e * m + a];
            }
        }
        Some(total)
    }
}

/// Point `i`'s block of `J^T B` (point-major: `3 m` values a point, parameter by axis) from the
/// pairs `(i, j)`, `lo <= i < hi < j` apart from repeated readings of one pose: pair `(i, j)`'s
/// row `g = u^T (J_i - J_j)` adds `g um^T` to point `i`'s block and subtracts it from point
/// `j`'s (the pair's two entries of `B` are `um^T` and `-um^T`). Stops early when `stop` is set.
fn pair_blocks(
    pts: &[Vector3<f64>],
    jac: &[f64],
    meas: &[Vector3<f64>],
    pose: &[usize],
    m: usize,
    (lo, hi): (usize, usize),
    stop: &Interrupt,
) -> Vec<f64> {
    let n = pts.len();
    let w = 3 * m;
    let mut b = vec![0.0; w * n];
    let mut g = vec![0.0; m];
    for i in lo..hi {
        if stop.is_set() {
            break;
        }
        let ji = &jac[i * w..(i + 1) * w];
        for j in i + 1..n {
            if pose[i] == pose[j] {
                continue;
            }
            let d = pts[i] - pts[j];
            let l = d.norm();
            let u = if l > 0.0 { d / l } else { Vector3::zeros() };
            diff_row(ji, &jac[j * w..(j + 1) * w], &u, &mut g);
            let dm = meas[i] - meas[j];
            let lm = dm.norm();
            let um = if lm > 0.0 { dm / lm } else { Vector3::zeros() };
            let (head, tail) = b.split_at_mut(j * w);
            let (bi, bj) = (&mut head[i * w..(i + 1) * w], &mut tail[..w]);
            for (k, &gk) in g.iter().enumerate() {
                for e in 0..3 {
                    let v = gk * um[e];
                    bi[3 * k + e] += v;
                    bj[3 * k + e] -= v;
                }
            }
        }
    }
    b
}

/// `Problem::jtb_gram` on one thread, visiting each pair once (`pair_blocks`). All `N` blocks
/// are held (`3 m N` values), so this is for the problems too small to spread over threads.
fn gram_once(
    pts: &[Vector3<f64>],
    jac: &[f64],
    meas: &[Vector3<f64>],
    pose: &[usize],
    m: usize,
    stop: &Interrupt,
) -> Option<Vec<f64>> {
    let b = pair_blocks(pts, jac, meas, pose, m, (0, pts.len()), stop);
    if stop.is_set() {
        return None;
    }
    let w = 3 * m;
    let mut c = vec![0.0; m * m];
    for blk in b.chunks_exact(w) {
        for a in 0..m {
            let ba = &blk[3 * a..3 * a + 3];
            for e in a..m {
                let be = &blk[3 * e..3 * e + 3];
                c[a * m + e] += ba[0] * be[0] + ba[1] * be[1] + ba[2] * be[2];
            }
        }
    }
    for a in 0..m {
        for e in 0..a {
            c[a * m + e] = c[e * m + a];
        }
    }
    Some(c)
}

/// Residual statistics of one point in parameter space.
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualSummary {
    pub rms: f64,
    pub max_abs: f64,
    pub per_point: Vec<f64>,
}

/// The encoder location stored after the `m` error variables.
pub fn encoder(x: &[f64], m: usize) -> Vector3<f64> {
    Vector3::new(x[m], x[m + 1], x[m + 2])
}

#[cfg(test)]
mod tests {
    use super::*;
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
        let MeasuredValues::Points(v) = &p.meas.values else {
            unreachable!()
        };
        let once = gram_once(&p.pts, &p.jac, v, &p.point, m, &p.interrupt).unwrap();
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
