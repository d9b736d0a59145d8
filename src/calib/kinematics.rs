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
//! stored after the tool in the geometry vector. A row measured on target `k` sees only its own
//! offset. Everything here is in millimetres and radians.

use nalgebra::{Matrix3, Vector3};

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
/// then `x_k, y_k, z_k` for each extra target `k = 2..` (see `ParamKind::Target`).
#[derive(Debug, Clone, PartialEq)]
pub struct Geometry {
    pub values: Vec<f64>,
    pub joints: usize,
}

impl Geometry {
    pub fn new(rows: &[DhRow], tool: &Tool) -> Self {
        let mut values = Vec::with_capacity(rows.len() * 4 + TOOL_PARAMS);
        for r in rows {
            values.extend_from_slice(&[r.d, r.a, r.alpha, r.theta]);
        }
        values.extend_from_slice(&[tool.x, tool.y, tool.z, tool.rx, tool.ry, tool.rz]);
        Geometry {
            values,
            joints: rows.len(),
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
        1 + (self
            .values
            .len()
            .saturating_sub(4 * self.joints + TOOL_PARAMS))
            / 3
    }

    /// The offset of target `t` (0-based: 0 is the tool point) in the last link frame.
    pub fn target_offset(&self, t: usize) -> Vector3<f64> {
        let base = if t == 0 {
            4 * self.joints
        } else {
            4 * self.joints + TOOL_PARAMS + 3 * (t - 1)
        };
        let v = &self.values[base..base + 3];
        Vector3::new(v[0], v[1], v[2])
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

/// What one geometry entry is: which joint (or the tool) and which quantity.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ParamKind {
    D(usize),
    A(usize),
    Alpha(usize),
    Theta(usize),
    ToolX,
    ToolY,
    ToolZ,
    ToolRx,
    ToolRy,
    ToolRz,
    /// Offset of an extra target: `Target(t, axis)` with `t >= 1` the 0-based target (so
    /// `Target(1, 0)` is `tool2_x`) and `axis` 0, 1, 2 for x, y, z.
    Target(usize, usize),
}

/// Most targets one dataset may carry.
pub const MAX_TARGETS: usize = 16;

impl ParamKind {
    /// Index of this entry in the flat geometry vector of a robot with `joints` joints.
    pub fn index(self, joints: usize) -> usize {
        match self {
            ParamKind::D(i) => 4 * i,
            ParamKind::A(i) => 4 * i + 1,
            ParamKind::Alpha(i) => 4 * i + 2,
            ParamKind::Theta(i) => 4 * i + 3,
            ParamKind::ToolX => 4 * joints,
            ParamKind::ToolY => 4 * joints + 1,
            ParamKind::ToolZ => 4 * joints + 2,
            ParamKind::ToolRx => 4 * joints + 3,
            ParamKind::ToolRy => 4 * joints + 4,
            ParamKind::ToolRz => 4 * joints + 5,
            ParamKind::Target(t, axis) => 4 * joints + TOOL_PARAMS + 3 * (t - 1) + axis,
        }
    }

    pub fn from_index(index: usize, joints: usize) -> Self {
        if index < 4 * joints {
            let i = index / 4;
            match index % 4 {
                0 => ParamKind::D(i),
                1 => ParamKind::A(i),
                2 => ParamKind::Alpha(i),
                _ => ParamKind::Theta(i),
            }
        } else if index >= 4 * joints + TOOL_PARAMS {
            let k = index - 4 * joints - TOOL_PARAMS;
            ParamKind::Target(k / 3 + 1, k % 3)
        } else {
            match index - 4 * joints {
                0 => ParamKind::ToolX,
                1 => ParamKind::ToolY,
                2 => ParamKind::ToolZ,
                3 => ParamKind::ToolRx,
                4 => ParamKind::ToolRy,
                _ => ParamKind::ToolRz,
            }
        }
    }

    /// True for the angles (alpha, theta, tool rx/ry/rz), false for lengths.
    pub fn is_angle(self) -> bool {
        matches!(
            self,
            ParamKind::Alpha(_)
                | ParamKind::Theta(_)
                | ParamKind::ToolRx
                | ParamKind::ToolRy
                | ParamKind::ToolRz
        )
    }

    pub fn is_tool(self) -> bool {
        matches!(
            self,
            ParamKind::ToolX
                | ParamKind::ToolY
                | ParamKind::ToolZ
                | ParamKind::ToolRx
                | ParamKind::ToolRy
                | ParamKind::ToolRz
                | ParamKind::Target(..)
        )
    }

    /// The target whose offset this is (0 for the tool's x, y, z), or `None`.
    pub fn target(self) -> Option<usize> {
        match self {
            ParamKind::ToolX | ParamKind::ToolY | ParamKind::ToolZ => Some(0),
            ParamKind::Target(t, _) => Some(t),
            _ => None,
        }
    }

    /// The user-facing name: `d1..dn`, `a1..an`, `alpha1..alphan`, `theta1..thetan`, `tool_*`.
    pub fn name(self) -> String {
        match self {
            ParamKind::D(i) => format!("d{}", i + 1),
            ParamKind::A(i) => format!("a{}", i + 1),
            ParamKind::Alpha(i) => format!("alpha{}", i + 1),
            ParamKind::Theta(i) => format!("theta{}", i + 1),
            ParamKind::ToolX => "tool_x".into(),
            ParamKind::ToolY => "tool_y".into(),
            ParamKind::ToolZ => "tool_z".into(),
            ParamKind::ToolRx => "tool_rx".into(),
            ParamKind::ToolRy => "tool_ry".into(),
            ParamKind::ToolRz => "tool_rz".into(),
            ParamKind::Target(t, axis) => format!("tool{}_{}", t + 1, ["x", "y", "z"][axis.min(2)]),
        }
    }

    /// Parses a user-facing name for a robot with `joints` joints.
    pub fn parse(name: &str, joints: usize) -> Option<Self> {
        let tool = match name {
            "tool_x" => Some(ParamKind::ToolX),
            "tool_y" => Some(ParamKind::ToolY),
            "tool_z" => Some(ParamKind::ToolZ),
            "tool_rx" => Some(ParamKind::ToolRx),
            "tool_ry" => Some(ParamKind::ToolRy),
            "tool_rz" => Some(ParamKind::ToolRz),
            _ => None,
        };
        if tool.is_some() {
            return tool;
        }
        if let Some(rest) = name.strip_prefix("tool") {
            // tool2_x .. tool16_z: the offsets of extra targets.
            let (k, axis) = rest.split_once('_')?;
            let axis = ["x", "y", "z"].iter().position(|a| *a == axis)?;
            if k.is_empty() || !k.bytes().all(|b| b.is_ascii_digit()) || k.starts_with('0') {
                return None;
            }
            let k: usize = k.parse().ok()?;
            return (2..=MAX_TARGETS)
                .contains(&k)
                .then_some(ParamKind::Target(k - 1, axis));
        }
        let (ctor, digits): (fn(usize) -> ParamKind, &str) =
            if let Some(rest) = name.strip_prefix("alpha") {
                (ParamKind::Alpha, rest)
            } else if let Some(rest) = name.strip_prefix("theta") {
                (ParamKind::Theta, rest)
            } else if let Some(rest) = name.strip_prefix('d') {
                (ParamKind::D, rest)
            } else if let Some(rest) = name.strip_prefix('a') {
                (ParamKind::A, rest)
            } else {
                return None;
            };
        if digits.is_empty()
            || !digits.bytes().all(|b| b.is_ascii_digit())
            || digits.starts_with('0')
        {
            return None;
        }
        let k: usize = digits.parse().ok()?;
        (1..=joints).contains(&k).then(|| ctor(k - 1))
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
}

impl Frames {
    pub fn with_joints(n: usize) -> Self {
        Frames {
            origins: vec![Vector3::zeros(); n + 1],
            rots: vec![Matrix3::identity(); n + 1],
            point: Vector3::zeros(),
            target: 0,
        }
    }
}

/// Computes all frames for joint angles `q` (radians, DH offsets not included) into `out`.
pub fn frames_into(geo: &Geometry, q: &[f64], out: &mut Frames) {
    let n = geo.joints;
    debug_assert_eq!(q.len(), n);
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
    frames_into(geo, q, out);
    if target > 0 {
        let n = geo.joints;
        out.point = out.origins[n] + out.rots[n] * geo.target_offset(target);
        out.target = target;
    }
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
            ParamKind::Theta(i) => {
                let z = frames.rots[i].column(2).into_owned();
                z.cross(&(p - frames.origins[i]))
            }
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
        };
        jac[c] = col.x;
        jac[m + c] = col.y;
        jac[2 * m + c] = col.z;
    }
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
    fn names_round_trip_and_reject_unknown() {
        for idx in 0..(4 * 6 + 6) {
            let k = ParamKind::from_index(idx, 6);
            assert_eq!(ParamKind::parse(&k.name(), 6), Some(k));
            assert_eq!(k.index(6), idx);
        }
        for bad in [
            "d0", "d7", "theta", "a01", "beta2", "tool_q", "D1", "", "tool1_x", "tool2_w",
            "tool02_x", "tool17_x", "tool2_rx",
        ] {
            assert_eq!(ParamKind::parse(bad, 6), None, "{bad}");
        }
        for (name, k) in [
            ("tool2_x", ParamKind::Target(1, 0)),
            ("tool3_z", ParamKind::Target(2, 2)),
        ] {
            assert_eq!(ParamKind::parse(name, 6), Some(k));
            assert_eq!(k.name(), name);
            assert_eq!(ParamKind::from_index(k.index(6), 6), k);
        }
        assert_eq!(ParamKind::Target(2, 2).index(6), 4 * 6 + 6 + 3 + 2);
    }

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
