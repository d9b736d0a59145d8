//! What each entry of the geometry vector is, its user-facing name and its unit.
//!
//! The layout of a robot with `n` joints (fixed by `n`, so an index never depends on the data):
//!
//! | entries | what |
//! |---|---|
//! | `4 n` | `d_i, a_i, alpha_i, theta_i` per joint |
//! | 6 | the tool `x, y, z, rx, ry, rz` |
//! | `n` | compliance `c_1..c_n` (rad per N m in the core) |
//! | `2 MAX_HARMONICS n` | transmission harmonics `h{i}_s{k}, h{i}_c{k}` (rad) |
//! | `3 (t - 1)` | the offsets of the extra targets `tool{k}_x..z` |

use super::TOOL_PARAMS;

/// Most targets one dataset may carry.
pub const MAX_TARGETS: usize = 16;
/// Highest harmonic order `k` a transmission term may have.
pub const MAX_HARMONICS: usize = 4;
/// Harmonic orders the automatic choice and `--harmonics` use unless told otherwise.
pub const DEFAULT_HARMONICS: usize = 2;

/// Compliance at interfaces is in degrees per kN m: the core's rad per N m times this.
const COMPLIANCE_TO_USER: f64 = 180.0 / std::f64::consts::PI * 1000.0;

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
    /// Joint compliance `c_i` (0-based joint): `dtheta_i = c_i tau_i(q)`, `tau_i` the gravity
    /// torque about the joint's axis.
    Compliance(usize),
    /// A transmission harmonic of joint `joint` (0-based), order `order` (1-based):
    /// `dtheta_i += s sin(k q_i)` (`cos: false`) or `c cos(k q_i)` (`cos: true`).
    Harmonic {
        joint: usize,
        order: usize,
        cos: bool,
    },
    /// Offset of an extra target: `Target(t, axis)` with `t >= 1` the 0-based target (so
    /// `Target(1, 0)` is `tool2_x`) and `axis` 0, 1, 2 for x, y, z.
    Target(usize, usize),
}

/// Index of the first compliance entry.
pub(super) fn compliance_start(joints: usize) -> usize {
    4 * joints + TOOL_PARAMS
}

/// Index of the first harmonic entry.
pub(super) fn harmonics_start(joints: usize) -> usize {
    compliance_start(joints) + joints
}

/// Index of the first extra target's offset: the geometry's length without extra targets.
pub(super) fn targets_start(joints: usize) -> usize {
    harmonics_start(joints) + 2 * MAX_HARMONICS * joints
}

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
            ParamKind::Compliance(i) => compliance_start(joints) + i,
            ParamKind::Harmonic { joint, order, cos } => {
                harmonics_start(joints) + 2 * (joint * MAX_HARMONICS + order - 1) + usize::from(cos)
            }
            ParamKind::Target(t, axis) => targets_start(joints) + 3 * (t - 1) + axis,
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
        } else if index >= targets_start(joints) {
            let k = index - targets_start(joints);
            ParamKind::Target(k / 3 + 1, k % 3)
        } else if index >= harmonics_start(joints) {
            let k = index - harmonics_start(joints);
            ParamKind::Harmonic {
                joint: k / (2 * MAX_HARMONICS),
                order: (k % (2 * MAX_HARMONICS)) / 2 + 1,
                cos: k % 2 == 1,
            }
        } else if index >= compliance_start(joints) {
            ParamKind::Compliance(index - compliance_start(joints))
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

    /// True for the angles (alpha, theta, tool rx/ry/rz, harmonics), false for lengths and
    /// compliances.
    pub fn is_angle(self) -> bool {
        matches!(
            self,
            ParamKind::Alpha(_)
                | ParamKind::Theta(_)
                | ParamKind::ToolRx
                | ParamKind::ToolRy
                | ParamKind::ToolRz
                | ParamKind::Harmonic { .. }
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

    /// Compliance and transmission terms: errors of the joint angle that depend on the pose.
    pub fn is_nongeometric(self) -> bool {
        matches!(self, ParamKind::Compliance(_) | ParamKind::Harmonic { .. })
    }

    /// The joint whose angle this entry moves (0-based): the offset, compliance and harmonics.
    pub fn angle_of_joint(self) -> Option<usize> {
        match self {
            ParamKind::Theta(i) | ParamKind::Compliance(i) => Some(i),
            ParamKind::Harmonic { joint, .. } => Some(joint),
            _ => None,
        }
    }

    /// The unit at every interface: `mm`, `deg`, or `deg/kNm` for a compliance.
    pub fn unit(self) -> &'static str {
        match self {
            ParamKind::Compliance(_) => "deg/kNm",
            k if k.is_angle() => "deg",
            _ => "mm",
        }
    }

    /// A core value (mm, rad, rad per N m) in this entry's interface unit.
    pub fn to_user(self, v: f64) -> f64 {
        match self {
            ParamKind::Compliance(_) => v * COMPLIANCE_TO_USER,
            k if k.is_angle() => v.to_degrees(),
            _ => v,
        }
    }

    /// An interface value (see `unit`) in the core's units.
    pub fn from_user(self, v: f64) -> f64 {
        match self {
            ParamKind::Compliance(_) => v / COMPLIANCE_TO_USER,
            k if k.is_angle() => v.to_radians(),
            _ => v,
        }
    }

    /// The target whose offset this is (0 for the tool's x, y, z), or `None`.
    pub fn target(self) -> Option<usize> {
        match self {
            ParamKind::ToolX | ParamKind::ToolY | ParamKind::ToolZ => Some(0),
            ParamKind::Target(t, _) => Some(t),
            _ => None,
        }
    }

    /// The user-facing name: `d1..dn`, `a1..an`, `alpha1..alphan`, `theta1..thetan`, `tool_*`,
    /// `c1..cn`, `h{i}_s{k}` and `h{i}_c{k}`.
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
            ParamKind::Compliance(i) => format!("c{}", i + 1),
            ParamKind::Harmonic { joint, order, cos } => {
                format!("h{}_{}{}", joint + 1, if cos { 'c' } else { 's' }, order)
            }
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
            let k = ordinal(k)?;
            return (2..=MAX_TARGETS)
                .contains(&k)
                .then_some(ParamKind::Target(k - 1, axis));
        }
        let joint = |digits: &str| ordinal(digits).filter(|k| (1..=joints).contains(k));
        if let Some(rest) = name.strip_prefix('h') {
            // h{i}_s{k}, h{i}_c{k}: transmission harmonics.
            let (i, term) = rest.split_once('_')?;
            let cos = match term.as_bytes().first()? {
                b's' => false,
                b'c' => true,
                _ => return None,
            };
            let order = ordinal(&term[1..]).filter(|k| (1..=MAX_HARMONICS).contains(k))?;
            return Some(ParamKind::Harmonic {
                joint: joint(i)? - 1,
                order,
                cos,
            });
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
            } else if let Some(rest) = name.strip_prefix('c') {
                (ParamKind::Compliance, rest)
            } else {
                return None;
            };
        joint(digits).map(|k| ctor(k - 1))
    }
}

/// A positive decimal without a leading zero (`1`, `12`; not `01`, `+1` or empty).
fn ordinal(digits: &str) -> Option<usize> {
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) || digits.starts_with('0') {
        return None;
    }
    digits.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_reject_unknown() {
        for idx in 0..targets_start(6) + 6 {
            let k = ParamKind::from_index(idx, 6);
            assert_eq!(ParamKind::parse(&k.name(), 6), Some(k), "{idx}");
            assert_eq!(k.index(6), idx);
        }
        for bad in [
            "d0", "d7", "theta", "a01", "beta2", "tool_q", "D1", "", "tool1_x", "tool2_w",
            "tool02_x", "tool17_x", "tool2_rx", "c0", "c7", "h0_s1", "h1_s0", "h1_s5", "h1_x1",
            "h7_c1", "h1_c", "h1", "h1s1",
        ] {
            assert_eq!(ParamKind::parse(bad, 6), None, "{bad}");
        }
        for (name, k) in [
            ("tool2_x", ParamKind::Target(1, 0)),
            ("tool3_z", ParamKind::Target(2, 2)),
            ("c2", ParamKind::Compliance(1)),
            (
                "h3_c2",
                ParamKind::Harmonic {
                    joint: 2,
                    order: 2,
                    cos: true,
                },
            ),
        ] {
            assert_eq!(ParamKind::parse(name, 6), Some(k));
            assert_eq!(k.name(), name);
            assert_eq!(ParamKind::from_index(k.index(6), 6), k);
        }
        assert_eq!(ParamKind::Target(2, 2).index(6), targets_start(6) + 3 + 2);
    }

    #[test]
    fn units_convert_both_ways() {
        let c = ParamKind::Compliance(1);
        assert_eq!(c.unit(), "deg/kNm");
        // 1e-5 rad per N m is 0.573 deg per kN m.
        assert!((c.to_user(1e-5) - 0.572_957_795).abs() < 1e-9);
        assert!((c.from_user(c.to_user(3e-6)) - 3e-6).abs() < 1e-18);
        let h = ParamKind::parse("h1_s1", 6).unwrap();
        assert_eq!(h.unit(), "deg");
        assert!((h.to_user(std::f64::consts::PI) - 180.0).abs() < 1e-12);
        assert_eq!(ParamKind::A(0).to_user(2.5), 2.5);
    }
}
