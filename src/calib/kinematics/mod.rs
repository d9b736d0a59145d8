//! Standard Denavit-Hartenberg kinematics of an n-joint revolute serial robot (Appendix D).
//!
//! `A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)` with `theta_i = q_i + offset_i`, and the tool
//! `A_tool = Tx(x) Ty(y) Tz(z) Rz(rz) Ry(ry) Rx(rx)` (eq. 3.3). The measured point is the tool
//! frame's origin, `p = o_n + R_n [x y z]^T`, so the tool orientation never moves it.
//!
//! Analytic derivatives of `p` (frame `i-1` has origin `o_{i-1}` and axis `z_{i-1}`; frame `i`
//! has origin `o_i` and axis `x_i`):
//! `dp/dtheta_i = z_{i-1} x (p - o_{i-1})`, `dp/dd_i = z_{i-1}`, `dp/da_i = x_i`,
//! `dp/dalpha_i = x_i x (p - o_i)`, `dp/dtool_{x,y,z} = R_n e_{x,y,z}`; tool angles give zero.
//!
//! Several targets (reflectors) on one tool: target 1 is the tool frame's origin; target
//! `k >= 2` is the point `o_n + R_n [x_k y_k z_k]^T`, its offset `tool{k}_x, tool{k}_y, tool{k}_z`
//! stored at the end of the geometry vector. A row measured on target `k` sees only its own
//! offset. Everything here is in millimetres and radians.
//!
//! The tool frame's orientation `R = R_n Rz(rz) Ry(ry) Rx(rx)` (6D data) moves by the angular
//! velocity `w` (`dR = [w]x R`, base frame): `dw/dtheta_i = z_{i-1}`, `dw/dalpha_i = x_i`,
//! lengths and tool offsets give zero, `dw/dtool_rz = R_n e_z`, `dw/dtool_ry = R_n Rz e_y`,
//! `dw/dtool_rx = R_n Rz Ry e_x` (`rotation_jacobian`).
//!
//! The joint angle may also carry pose-dependent errors (`gravity`): compliance
//! `dtheta_i = c_i tau_i(q)` and transmission harmonics `s_ik sin(k q_i) + c_ik cos(k q_i)`.
//! Each moves the point as the joint offset does, so its Jacobian column is `theta_i`'s times
//! `tau_i`, `sin(k q_i)` or `cos(k q_i)`. `param` gives the layout of the geometry vector.

mod gravity;
mod param;

pub use gravity::{MassModel, STANDARD_GRAVITY};
pub use param::{DEFAULT_HARMONICS, MAX_HARMONICS, MAX_TARGETS, ParamKind};

use nalgebra::{Matrix3, Vector3};
use param::{compliance_start, harmonics_start, targets_start};
use std::sync::Arc;

/// One DH row: `d`, `a` in mm, `alpha` and the joint offset `theta` in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhRow {
    pub d: f64,
    pub a: f64,
    pub alpha: f64,
    pub theta: f64,
}

/// Tool frame in the last link frame: translation in mm, RPY angles in radians.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tool {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub rx: f64,
    pub ry: f64,
    pub rz: f64,
}

/// Number of tool parameters appended after the `4 n` joint parameters.
pub const TOOL_PARAMS: usize = 6;

/// The flat geometry vector: `[d_1, a_1, alpha_1, theta_1, ..., d_n, ..., theta_n, x, y, z, rx, ry, rz]`,
/// the compliances and harmonics, then `x_k, y_k, z_k` for each extra target `k = 2..` (see
/// `param` for the layout), with the masses the compliance's torques come from.
#[derive(Debug, Clone, PartialEq)]
pub struct Geometry {
    pub values: Vec<f64>,
    pub joints: usize,
    pub masses: Arc<MassModel>,
}

impl Geometry {
    /// The geometry of `rows` and `tool`, without pose-dependent errors, with default masses.
    pub fn new(rows: &[DhRow], tool: &Tool) -> Self {
        let n = rows.len();
        let mut values = Vec::with_capacity(targets_start(n));
        for r in rows {
            values.extend_from_slice(&[r.d, r.a, r.alpha, r.theta]);
        }
        values.extend_from_slice(&[tool.x, tool.y, tool.z, tool.rx, tool.ry, tool.rz]);
        values.resize(targets_start(n), 0.0);
        Geometry {
            values,
            joints: n,
            masses: Arc::default(),
        }
    }

    /// The geometry with extra targets' offsets (mm, in the last link frame) appended.
    pub fn with_targets(rows: &[DhRow], tool: &Tool, targets: &[[f64; 3]]) -> Self {
        let mut g = Geometry::new(rows, tool);
        g.values.extend(targets.iter().flatten());
        g
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Number of targets: 1 (the tool point) plus the extra ones.
    pub fn targets(&self) -> usize {
        1 + (self.values.len().saturating_sub(targets_start(self.joints))) / 3
    }

    /// The offset of target `t` (0-based: 0 is the tool point) in the last link frame.
    pub fn target_offset(&self, t: usize) -> Vector3<f64> {
        let base = if t == 0 {
            4 * self.joints
        } else {
            ParamKind::Target(t, 0).index(self.joints)
        };
        let v = &self.values[base..base + 3];
        Vector3::new(v[0], v[1], v[2])
    }

    /// The compliances `c_1..c_n` (rad per N m).
    pub fn compliance(&self) -> &[f64] {
        &self.values[compliance_start(self.joints)..harmonics_start(self.joints)]
    }

    /// The harmonics: joint `i`'s `[s_1, c_1, s_2, c_2, ..]` at `2 MAX_HARMONICS i` (rad).
    pub fn harmonics(&self) -> &[f64] {
        &self.values[harmonics_start(self.joints)..targets_start(self.joints)]
    }

    /// True when some pose-dependent joint error is not zero.
    pub fn has_joint_errors(&self) -> bool {
        self.values[compliance_start(self.joints)..targets_start(self.joints)]
            .iter()
            .any(|v| *v != 0.0)
    }

    /// The same geometry with other masses.
    pub fn with_masses(mut self, masses: MassModel) -> Self {
        self.masses = Arc::new(masses);
        self
    }

    /// The gravity torques `tau_i` (N m) at readings `q` (rad), on the rigid geometry.
    pub fn torques(&self, q: &[f64], out: &mut [f64]) {
        self.torques_with(q, &mut Frames::with_joints(self.joints), out);
    }

    /// `torques` with `scratch` for the frames, for a caller taking many poses.
    pub fn torques_with(&self, q: &[f64], scratch: &mut Frames, out: &mut [f64]) {
        rigid_frames(self, q, scratch);
        self.masses.torques(scratch, &self.tool(), out);
    }

    /// The extra targets' offsets (targets 2..), mm.
    pub fn extra_targets(&self) -> Vec<[f64; 3]> {
        (1..self.targets())
            .map(|t| {
                let v = self.target_offset(t);
                [v.x, v.y, v.z]
            })
            .collect()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    pub fn row(&self, i: usize) -> DhRow {
        let v = &self.values[4 * i..4 * i + 4];
        DhRow {
            d: v[0],
            a: v[1],
            alpha: v[2],
            theta: v[3],
        }
    }

    pub fn tool(&self) -> Tool {
        let v = &self.values[4 * self.joints..];
        Tool {
            x: v[0],
            y: v[1],
            z: v[2],
            rx: v[3],
            ry: v[4],
            rz: v[5],
        }
    }
}

/// Frames of one configuration: origins `o_0..o_n` and rotations `R_0..R_n`, plus the measured
/// point: the tool point, or the point of extra target `target` (see `frames_into_target`).
#[derive(Debug, Clone)]
pub struct Frames {
    pub origins: Vec<Vector3<f64>>,
    pub rots: Vec<Matrix3<f64>>,
    pub point: Vector3<f64>,
    /// Which target `point` is (0: the tool point).
    pub target: usize,
    /// The joint readings (rad) and the gravity torques (N m) the frames were taken at: what
    /// the compliance and harmonic columns of the Jacobian scale `theta_i`'s by.
    pub q: Vec<f64>,
    pub tau: Vec<f64>,
    /// Scratch: the readings plus their pose-dependent errors.
    angles: Vec<f64>,
}

impl Frames {
    pub fn with_joints(n: usize) -> Self {
        Frames {
            origins: vec![Vector3::zeros(); n + 1],
            rots: vec![Matrix3::identity(); n + 1],
            point: Vector3::zeros(),
            target: 0,
            q: vec![0.0; n],
            tau: vec![0.0; n],
            angles: vec![0.0; n],
        }
    }
}

/// Computes all frames for joint angles `q` (radians, DH offsets not included) into `out`,
/// with the pose-dependent joint errors and the geometry's own gravity torques.
pub fn frames_into(geo: &Geometry, q: &[f64], out: &mut Frames) {
    frames_with(geo, q, None, 0, out);
}

/// As `frames_into`, for target `target` and with the gravity torques `tau` given (a problem
/// takes them once per pose, on its nominal geometry), or taken from the geometry if `None`.
pub fn frames_with(
    geo: &Geometry,
    q: &[f64],
    tau: Option<&[f64]>,
    target: usize,
    out: &mut Frames,
) {
    frames_known(geo, q, tau, target, geo.has_joint_errors(), out);
}

/// `frames_with` for a caller that knows whether `geo` has joint errors (`errors`, as
/// `has_joint_errors` says): a problem's passes over many poses of one geometry.
pub fn frames_known(
    geo: &Geometry,
    q: &[f64],
    tau: Option<&[f64]>,
    target: usize,
    errors: bool,
    out: &mut Frames,
) {
    let n = geo.joints;
    debug_assert_eq!(q.len(), n);
    debug_assert_eq!(errors, geo.has_joint_errors());
    out.q.copy_from_slice(q);
    match tau {
        Some(t) => out.tau.copy_from_slice(t),
        None => {
            rigid_frames(geo, q, out);
            let mut tau = std::mem::take(&mut out.tau);
            geo.masses.torques(out, &geo.tool(), &mut tau);
            out.tau = tau;
        }
    }
    if errors {
        let mut angles = std::mem::take(&mut out.angles);
        let (c, h) = (geo.compliance(), geo.harmonics());
        for i in 0..n {
            let mut dt = c[i] * out.tau[i];
            let hi = &h[2 * MAX_HARMONICS * i..2 * MAX_HARMONICS * (i + 1)];
            for (k, sc) in hi.chunks_exact(2).enumerate() {
                if sc[0] != 0.0 || sc[1] != 0.0 {
                    let (s, co) = ((k + 1) as f64 * q[i]).sin_cos();
                    dt += sc[0] * s + sc[1] * co;
                }
            }
            angles[i] = q[i] + dt;
        }
        rigid_frames(geo, &angles, out);
        out.angles = angles;
    } else if tau.is_some() {
        rigid_frames(geo, q, out);
    }
    if target > 0 {
        out.point = out.origins[n] + out.rots[n] * geo.target_offset(target);
        out.target = target;
    }
}

/// The frames of the DH angles `q + offset` alone, with the tool point.
fn rigid_frames(geo: &Geometry, q: &[f64], out: &mut Frames) {
    let n = geo.joints;
    let mut rot = Matrix3::identity();
    let mut org = Vector3::zeros();
    out.rots[0] = rot;
    out.origins[0] = org;
    let v = &geo.values;
    for i in 0..n {
        let (d, a, alpha, off) = (v[4 * i], v[4 * i + 1], v[4 * i + 2], v[4 * i + 3]);
        let (st, ct) = (q[i] + off).sin_cos();
        let (sa, ca) = alpha.sin_cos();
        let local = Matrix3::new(ct, -st * ca, st * sa, st, ct * ca, -ct * sa, 0.0, sa, ca);
        let local_t = Vector3::new(a * ct, a * st, d);
        org += rot * local_t;
        rot *= local;
        out.rots[i + 1] = rot;
        out.origins[i + 1] = org;
    }
    let t = &v[4 * n..4 * n + 3];
    out.point = org + rot * Vector3::new(t[0], t[1], t[2]);
    out.target = 0;
}

/// As `frames_into`, with `out.point` the point of target `target` (0: the tool point).
pub fn frames_into_target(geo: &Geometry, q: &[f64], target: usize, out: &mut Frames) {
    frames_with(geo, q, None, target, out);
}

/// Position of the tool point for joint angles `q` (radians, without DH offsets).
pub fn tool_point(geo: &Geometry, q: &[f64]) -> Vector3<f64> {
    let mut f = Frames::with_joints(geo.joints);
    frames_into(geo, q, &mut f);
    f.point
}

/// Writes `dp/d(geometry[idx])` for each `idx` in `selection` into the columns of `jac`
/// (row-major 3 x selection.len(), `jac[r * m + c]`).
pub fn point_jacobian(frames: &Frames, joints: usize, selection: &[usize], jac: &mut [f64]) {
    let m = selection.len();
    debug_assert!(jac.len() >= 3 * m);
    let p = frames.point;
    for (c, &idx) in selection.iter().enumerate() {
        let col = match ParamKind::from_index(idx, joints) {
            ParamKind::Theta(i) => theta_column(frames, i),
            ParamKind::D(i) => frames.rots[i].column(2).into_owned(),
            ParamKind::A(i) => frames.rots[i + 1].column(0).into_owned(),
            ParamKind::Alpha(i) => {
                let x = frames.rots[i + 1].column(0).into_owned();
                x.cross(&(p - frames.origins[i + 1]))
            }
            k
            @ (ParamKind::ToolX | ParamKind::ToolY | ParamKind::ToolZ | ParamKind::Target(..)) => {
                let axis = match k {
                    ParamKind::ToolX => 0,
                    ParamKind::ToolY => 1,
                    ParamKind::ToolZ => 2,
                    ParamKind::Target(_, a) => a,
                    _ => unreachable!(),
                };
                if k.target() == Some(frames.target) {
                    frames.rots[joints].column(axis).into_owned()
                } else {
                    Vector3::zeros()
                }
            }
            ParamKind::ToolRx | ParamKind::ToolRy | ParamKind::ToolRz => Vector3::zeros(),
            ParamKind::Compliance(i) => theta_column(frames, i) * frames.tau[i],
            ParamKind::Harmonic { joint, order, cos } => {
                let (s, c) = (order as f64 * frames.q[joint]).sin_cos();
                theta_column(frames, joint) * if cos { c } else { s }
            }
        };
        jac[c] = col.x;
        jac[m + c] = col.y;
        jac[2 * m + c] = col.z;
    }
}

/// Writes the tool frame's angular velocity per unit of each `geometry[idx]` in `selection`
/// into the columns of `jac` (row-major 3 x selection.len(), base frame); `tool` is the
/// geometry's tool (its angles).
pub fn rotation_jacobian(
    frames: &Frames,
    joints: usize,
    tool: &Tool,
    selection: &[usize],
    jac: &mut [f64],
) {
    let m = selection.len();
    debug_assert!(jac.len() >= 3 * m);
    let rn = frames.rots[joints];
    let z = |i: usize| frames.rots[i].column(2).into_owned();
    for (c, &idx) in selection.iter().enumerate() {
        let col = match ParamKind::from_index(idx, joints) {
            ParamKind::Theta(i) => z(i),
            ParamKind::Alpha(i) => frames.rots[i + 1].column(0).into_owned(),
            ParamKind::ToolRz => rn.column(2).into_owned(),
            ParamKind::ToolRy => rn * rot_z(tool.rz).column(1),
            ParamKind::ToolRx => rn * rot_z(tool.rz) * rot_y(tool.ry).column(0),
            ParamKind::Compliance(i) => z(i) * frames.tau[i],
            ParamKind::Harmonic { joint, order, cos } => {
                let (s, c) = (order as f64 * frames.q[joint]).sin_cos();
                z(joint) * if cos { c } else { s }
            }
            ParamKind::D(_)
            | ParamKind::A(_)
            | ParamKind::ToolX
            | ParamKind::ToolY
            | ParamKind::ToolZ
            | ParamKind::Target(..) => Vector3::zeros(),
        };
        jac[c] = col.x;
        jac[m + c] = col.y;
        jac[2 * m + c] = col.z;
    }
}

/// The tool frame's rotation `R_n Rz(rz) Ry(ry) Rx(rx)` of computed frames.
pub fn tool_rotation(frames: &Frames, joints: usize, tool: &Tool) -> Matrix3<f64> {
    frames.rots[joints] * rot_z(tool.rz) * rot_y(tool.ry) * rot_x(tool.rx)
}

/// `dp/dtheta_i = z_{i-1} x (p - o_{i-1})`.
fn theta_column(frames: &Frames, i: usize) -> Vector3<f64> {
    frames.rots[i]
        .column(2)
        .into_owned()
        .cross(&(frames.point - frames.origins[i]))
}

/// Full tool pose (rotation, translation) including the tool orientation; used for exports.
pub fn tool_pose(geo: &Geometry, q: &[f64]) -> (Matrix3<f64>, Vector3<f64>) {
    let mut f = Frames::with_joints(geo.joints);
    frames_into(geo, q, &mut f);
    let t = geo.tool();
    let r = rot_z(t.rz) * rot_y(t.ry) * rot_x(t.rx);
    (f.rots[geo.joints] * r, f.point)
}

pub fn rot_x(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

pub fn rot_y(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

pub fn rot_z(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_extra_target_sees_only_its_own_offset() {
        let rows = [
            DhRow {
                d: 300.0,
                a: 50.0,
                alpha: 1.2,
                theta: 0.3,
            },
            DhRow {
                d: 0.0,
                a: 250.0,
                alpha: 0.0,
                theta: -0.5,
            },
        ];
        let tool = Tool {
            x: 10.0,
            y: -5.0,
            z: 80.0,
            ..Default::default()
        };
        let geo = Geometry::with_targets(&rows, &tool, &[[40.0, 70.0, 120.0], [-30.0, 0.0, 60.0]]);
        assert_eq!(geo.targets(), 3);
        let q = [0.4, -1.1];
        let sel: Vec<usize> = (0..geo.len()).collect();
        let m = sel.len();
        for t in 0..3 {
            let mut f = Frames::with_joints(2);
            frames_into_target(&geo, &q, t, &mut f);
            let mut jac = vec![0.0; 3 * m];
            point_jacobian(&f, 2, &sel, &mut jac);
            for (c, &idx) in sel.iter().enumerate() {
                let h = 1e-6;
                let (mut gp, mut gm) = (geo.clone(), geo.clone());
                gp.values[idx] += h;
                gm.values[idx] -= h;
                let (mut fp, mut fm) = (Frames::with_joints(2), Frames::with_joints(2));
                frames_into_target(&gp, &q, t, &mut fp);
                frames_into_target(&gm, &q, t, &mut fm);
                let fd = (fp.point - fm.point) / (2.0 * h);
                for r in 0..3 {
                    assert!(
                        (jac[r * m + c] - fd[r]).abs() < 1e-6,
                        "target {t} column {c}: {} vs {}",
                        jac[r * m + c],
                        fd[r]
                    );
                }
            }
        }
    }
}
