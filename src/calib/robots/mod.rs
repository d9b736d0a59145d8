//! Robot descriptions and the dissertation's presets as data: HP20D (Table 2.1, tool of §4.1),
//! MH5-Hi (Table 2.2, tool of eq. 3.6, Table 2.3 resolutions), MH6 (Table 2.4, tool of eq. 3.7).
//! `RobotSpec` is the user-facing form (degrees and mm); `Robot` is the core form (radians).
//! The reference errors are the dissertation's Stage 2 estimates (Tables 4.1, 4.3, 4.6), used as
//! the default "true robot" of the simulator.

use super::kinematics::{DhRow, Geometry, MAX_TARGETS, MassModel, ParamKind, Tool};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

mod presets;

pub use presets::{MH5_HI_PULSES, MH5_PULSES, find_preset, presets, reference_estimates};

/// A robot in the core's units (mm, radians).
#[derive(Debug, Clone, PartialEq)]
pub struct Robot {
    pub name: String,
    pub rows: Vec<DhRow>,
    pub tool: Tool,
    /// Offsets of extra targets (reflectors 2.. on the tool, mm in the last link frame).
    pub targets: Vec<[f64; 3]>,
    pub pulses_per_rev: Option<Vec<f64>>,
    /// Joint limits `[min, max]` in radians (joint readings, without DH offsets), if known.
    pub limits: Option<Vec<[f64; 2]>>,
    /// The masses behind the compliance's gravity torques.
    pub masses: MassModel,
    /// Pose-dependent joint errors (compliance, harmonics) in core units: zero unless given.
    pub joint_errors: Vec<(ParamKind, f64)>,
}

impl Robot {
    pub fn joints(&self) -> usize {
        self.rows.len()
    }

    /// Rows (0-based) of `q` (row-major, radians) outside the joint limits, with the first
    /// offending joint (0-based); empty when the robot has no limits.
    pub fn outside_limits(&self, q: &[f64]) -> Vec<(usize, usize)> {
        let Some(lim) = &self.limits else {
            return Vec::new();
        };
        let n = self.joints().max(1);
        let tol = 1e-9;
        q.chunks_exact(n)
            .enumerate()
            .filter_map(|(row, qs)| {
                qs.iter()
                    .zip(lim)
                    .position(|(v, l)| *v < l[0] - tol || *v > l[1] + tol)
                    .map(|j| (row, j))
            })
            .collect()
    }

    pub fn geometry(&self) -> Geometry {
        let mut g = Geometry::with_targets(&self.rows, &self.tool, &self.targets)
            .with_masses(self.masses.clone());
        for (k, v) in &self.joint_errors {
            g.values[k.index(self.joints())] = *v;
        }
        g
    }

    pub fn to_spec(&self) -> RobotSpec {
        RobotSpec {
            name: self.name.clone(),
            joints: self
                .rows
                .iter()
                .map(|r| DhRowSpec {
                    d: r.d,
                    a: r.a,
                    alpha: r.alpha.to_degrees(),
                    theta: r.theta.to_degrees(),
                })
                .collect(),
            tool: ToolSpec {
                x: self.tool.x,
                y: self.tool.y,
                z: self.tool.z,
                rx: self.tool.rx.to_degrees(),
                ry: self.tool.ry.to_degrees(),
                rz: self.tool.rz.to_degrees(),
            },
            targets: self
                .targets
                .iter()
                .map(|t| TargetSpec {
                    x: t[0],
                    y: t[1],
                    z: t[2],
                })
                .collect(),
            pulses_per_rev: self.pulses_per_rev.clone(),
            limits: self.limits.as_ref().map(|l| {
                l.iter()
                    // Rounded to 1e-9 degrees so that a limit given as 60 reads back as 60.
                    .map(|l| l.map(|v| (v.to_degrees() * 1e9).round() / 1e9))
                    .collect()
            }),
            masses: self
                .masses
                .links
                .as_ref()
                .map(|l| l.iter().copied().map(MassSpec::from_core).collect()),
            payload: self.masses.payload.map(MassSpec::from_core),
            gravity: (self.masses.gravity != MassModel::default().gravity)
                .then(|| self.masses.gravity.into()),
            nongeometric: self
                .joint_errors
                .iter()
                .map(|(k, v)| (k.name(), k.to_user(*v)))
                .collect(),
        }
    }
}

/// One DH row as users write it: mm and degrees; `theta` is the joint offset (e.g. 90 for joint 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct DhRowSpec {
    #[schema(minimum = -100_000.0, maximum = 100_000.0)]
    pub d: f64,
    #[schema(minimum = -100_000.0, maximum = 100_000.0)]
    pub a: f64,
    #[schema(minimum = -3600.0, maximum = 3600.0)]
    pub alpha: f64,
    #[serde(default)]
    #[schema(minimum = -3600.0, maximum = 3600.0)]
    pub theta: f64,
}

/// Declares a user-facing struct that opens with an offset `x, y, z` in mm (each 0 when left
/// out, within 100 m), followed by `rest`: the tool and the extra targets share these fields.
macro_rules! offset_spec {
    ($(#[$doc:meta])* $name:ident { $($rest:tt)* }) => {
        $(#[$doc])*
        #[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize, utoipa::ToSchema)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            #[serde(default)]
            #[schema(minimum = -100_000.0, maximum = 100_000.0)]
            pub x: f64,
            #[serde(default)]
            #[schema(minimum = -100_000.0, maximum = 100_000.0)]
            pub y: f64,
            #[serde(default)]
            #[schema(minimum = -100_000.0, maximum = 100_000.0)]
            pub z: f64,
            $($rest)*
        }
    };
}

offset_spec! {
    /// The tool as users write it: mm and degrees.
    ToolSpec {
        #[serde(default)]
        #[schema(minimum = -3600.0, maximum = 3600.0)]
        pub rx: f64,
        #[serde(default)]
        #[schema(minimum = -3600.0, maximum = 3600.0)]
        pub ry: f64,
        #[serde(default)]
        #[schema(minimum = -3600.0, maximum = 3600.0)]
        pub rz: f64,
    }
}

offset_spec! {
    /// The offset of an extra target (reflector) on the tool, mm in the last link frame: the
    /// point whose parameters are `tool{k}_x, tool{k}_y, tool{k}_z` (`k = 2..`).
    TargetSpec {}
}

mod physics;

pub use physics::{MAX_MASS_KG, MassSpec};

/// A robot file (JSON): DH rows, tool, optional extra targets (`targets`: the offsets of
/// targets 2.., for data measured on several reflectors), optional pulses per revolution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RobotSpec {
    #[schema(min_length = 1, max_length = 64)]
    pub name: String,
    #[schema(min_items = 1, max_items = 12)]
    pub joints: Vec<DhRowSpec>,
    #[serde(default)]
    pub tool: ToolSpec,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    #[schema(max_items = 15)]
    pub targets: Vec<TargetSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pulses_per_rev: Option<Vec<f64>>,
    /// Optional joint limits, `[min, max]` in degrees per joint (joint readings as the
    /// controller reports them, without the DH offsets).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<Vec<[f64; 2]>>,
    /// Optional link masses for the compliance's gravity torques, one per joint: kg, and the
    /// centre of gravity in mm in that link's DH frame. Without them every frame origin holds
    /// 1 kg and the compliance absorbs the scale.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(max_items = 12)]
    pub masses: Option<Vec<MassSpec>>,
    /// Optional payload: kg, and its centre of gravity in mm in the tool frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload: Option<MassSpec>,
    /// Optional direction of gravity in the base frame (default `[0, 0, -1]`: a floor mount);
    /// `[0, 0, 1]` for a ceiling mount, a horizontal vector for a wall.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gravity: Option<[f64; 3]>,
    /// Pose-dependent joint errors by parameter name, as a calibration found them:
    /// compliance `c1..cn` in deg per kN m, harmonics `h{i}_s{k}`, `h{i}_c{k}` in degrees.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub nongeometric: BTreeMap<String, f64>,
}

/// Largest number of joints a robot file may have.
pub const MAX_JOINTS: usize = 12;
/// Largest length anywhere at an interface (a DH length, a tool offset, a measured
/// coordinate, a target), in mm: 100 m, far beyond any robot cell.
pub const MAX_LENGTH_MM: f64 = 100_000.0;
/// Largest angle anywhere at an interface (a DH angle, a joint reading, an orientation), in
/// degrees: ten turns.
pub const MAX_ANGLE_DEG: f64 = 3_600.0;
/// Largest axis resolution, in pulses per revolution.
pub const MAX_PULSES_PER_REV: f64 = 1e9;

/// A number at an interface that is not finite, or beyond its sanity limit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MagnitudeError {
    #[error("{what} is not a finite number")]
    NotFinite { what: String },
    #[error("{what} is {}, beyond the limit of \u{b1}{limit} {unit}", short_number(*.value))]
    Beyond {
        what: String,
        value: f64,
        limit: f64,
        unit: &'static str,
    },
}

/// Checks that `v` is finite and within `limit` in magnitude; the error names `what`.
pub fn check_magnitude(
    what: &str,
    v: f64,
    limit: f64,
    unit: &'static str,
) -> Result<(), MagnitudeError> {
    if !v.is_finite() {
        return Err(MagnitudeError::NotFinite { what: what.into() });
    }
    if v.abs() > limit {
        return Err(MagnitudeError::Beyond {
            what: what.into(),
            value: v,
            limit,
            unit,
        });
    }
    Ok(())
}

/// A refusal of a robot description; the message names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotError {
    #[error("robot name must be 1 to 64 characters")]
    Name,
    #[error("a robot needs 1 to {MAX_JOINTS} joints, this one has {0}")]
    JointCount(usize),
    #[error(transparent)]
    Magnitude(#[from] MagnitudeError),
    #[error("targets lists {0} extra targets; at most {max} are allowed", max = MAX_TARGETS - 1)]
    TooManyTargets(usize),
    #[error("{field} has {given} entries but the robot has {joints} joints")]
    PerJointCount {
        field: &'static str,
        given: usize,
        joints: usize,
    },
    #[error("pulses_per_rev of axis {0} must be positive")]
    PulsesNotPositive(usize),
    #[error("pulses_per_rev of axis {0} is beyond the limit of {MAX_PULSES_PER_REV}")]
    PulsesBeyond(usize),
    #[error("limits[{i}] (joint {joint}): min {lo} must be below max {hi} (degrees)", i = .joint - 1)]
    LimitsOrder { joint: usize, lo: f64, hi: f64 },
    /// A refusal of the masses, gravity or joint errors; the message names the field.
    #[error("{0}")]
    Physics(String),
}

/// A number for a message: exponent notation when huge (`1e300`, not 301 digits).
pub fn short_number(v: f64) -> String {
    if v.abs() >= 1e9 {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

impl RobotSpec {
    /// Checks the description and converts it to core units; the error names the field.
    pub fn to_robot(&self) -> Result<Robot, RobotError> {
        let name = self.name.trim();
        if name.is_empty() || name.len() > 64 {
            return Err(RobotError::Name);
        }
        if self.joints.is_empty() || self.joints.len() > MAX_JOINTS {
            return Err(RobotError::JointCount(self.joints.len()));
        }
        let mut rows = Vec::with_capacity(self.joints.len());
        for (i, j) in self.joints.iter().enumerate() {
            let at = |f: &str| format!("joint {} {f}", i + 1);
            check_magnitude(&at("d"), j.d, MAX_LENGTH_MM, "mm")?;
            check_magnitude(&at("a"), j.a, MAX_LENGTH_MM, "mm")?;
            check_magnitude(&at("alpha"), j.alpha, MAX_ANGLE_DEG, "degrees")?;
            check_magnitude(&at("theta"), j.theta, MAX_ANGLE_DEG, "degrees")?;
            rows.push(DhRow {
                d: j.d,
                a: j.a,
                alpha: j.alpha.to_radians(),
                theta: j.theta.to_radians(),
            });
        }
        let t = &self.tool;
        for (field, v) in [("x", t.x), ("y", t.y), ("z", t.z)] {
            check_magnitude(&format!("tool {field}"), v, MAX_LENGTH_MM, "mm")?;
        }
        for (field, v) in [("rx", t.rx), ("ry", t.ry), ("rz", t.rz)] {
            check_magnitude(&format!("tool {field}"), v, MAX_ANGLE_DEG, "degrees")?;
        }
        if self.targets.len() >= MAX_TARGETS {
            return Err(RobotError::TooManyTargets(self.targets.len()));
        }
        for (k, t) in self.targets.iter().enumerate() {
            for (field, v) in [("x", t.x), ("y", t.y), ("z", t.z)] {
                check_magnitude(
                    &format!("targets[{k}] (target {}) {field}", k + 2),
                    v,
                    MAX_LENGTH_MM,
                    "mm",
                )?;
            }
        }
        if let Some(p) = &self.pulses_per_rev {
            if p.len() != rows.len() {
                return Err(RobotError::PerJointCount {
                    field: "pulses_per_rev",
                    given: p.len(),
                    joints: rows.len(),
                });
            }
            if let Some(i) = p.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(RobotError::PulsesNotPositive(i + 1));
            }
            if let Some(i) = p.iter().position(|v| *v > MAX_PULSES_PER_REV) {
                return Err(RobotError::PulsesBeyond(i + 1));
            }
        }
        let limits = self.check_limits(rows.len())?;
        let masses = self.mass_model(rows.len())?;
        let joint_errors = self.joint_errors(rows.len())?;
        Ok(Robot {
            limits,
            masses,
            joint_errors,
            name: name.to_string(),
            rows,
            tool: Tool {
                x: t.x,
                y: t.y,
                z: t.z,
                rx: t.rx.to_radians(),
                ry: t.ry.to_radians(),
                rz: t.rz.to_radians(),
            },
            targets: self.targets.iter().map(|t| [t.x, t.y, t.z]).collect(),
            pulses_per_rev: self.pulses_per_rev.clone(),
        })
    }
}

impl RobotSpec {
    /// Checks `limits` (degrees) and converts them to radians; the error names the joint.
    fn check_limits(&self, joints: usize) -> Result<Option<Vec<[f64; 2]>>, RobotError> {
        let Some(lim) = &self.limits else {
            return Ok(None);
        };
        if lim.len() != joints {
            return Err(RobotError::PerJointCount {
                field: "limits",
                given: lim.len(),
                joints,
            });
        }
        for (i, [lo, hi]) in lim.iter().enumerate() {
            let at = |f: &str| format!("limits[{i}] (joint {}) {f}", i + 1);
            check_magnitude(&at("min"), *lo, MAX_ANGLE_DEG, "degrees")?;
            check_magnitude(&at("max"), *hi, MAX_ANGLE_DEG, "degrees")?;
            if lo >= hi {
                return Err(RobotError::LimitsOrder {
                    joint: i + 1,
                    lo: *lo,
                    hi: *hi,
                });
            }
        }
        Ok(Some(
            lim.iter()
                .map(|[a, b]| [a.to_radians(), b.to_radians()])
                .collect(),
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_found_in_any_case() {
        assert_eq!(find_preset("hp20d").unwrap().name, "HP20D");
        assert_eq!(find_preset("mh5-HI").unwrap().name, "MH5-Hi");
        assert!(find_preset("KR16").is_none());
        assert_eq!(find_preset("MH5-Hi").unwrap().rows[3].d, 305.0);
    }

    #[test]
    fn robot_spec_rejects_bad_fields_by_name() {
        let mut spec = find_preset("MH6").unwrap().to_spec();
        spec.joints[2].a = f64::NAN;
        assert!(
            spec.to_robot()
                .unwrap_err()
                .to_string()
                .contains("joint 3 a")
        );
        let mut spec = find_preset("MH6").unwrap().to_spec();
        spec.pulses_per_rev = Some(vec![1.0; 5]);
        assert!(
            spec.to_robot()
                .unwrap_err()
                .to_string()
                .contains("pulses_per_rev")
        );
        let mut spec = find_preset("MH6").unwrap().to_spec();
        spec.limits.as_mut().unwrap()[2] = [10.0, -10.0];
        assert!(
            spec.to_robot()
                .unwrap_err()
                .to_string()
                .contains("limits[2] (joint 3)")
        );
        let mut spec = find_preset("MH6").unwrap().to_spec();
        spec.limits.as_mut().unwrap().pop();
        assert!(
            spec.to_robot()
                .unwrap_err()
                .to_string()
                .contains("limits has 5 entries")
        );
    }

    #[test]
    fn limits_round_trip_and_flag_rows_outside() {
        let robot = find_preset("HP20D").unwrap();
        let spec = robot.to_spec();
        assert_eq!(spec.limits.as_ref().unwrap()[1], [-110.0, 155.0]);
        assert_eq!(spec.to_robot().unwrap(), robot);
        let inside = [0.0; 6];
        let mut outside = [0.0; 6];
        outside[4] = 240f64.to_radians();
        let q: Vec<f64> = inside.iter().chain(&outside).copied().collect();
        assert_eq!(robot.outside_limits(&q), vec![(1, 4)]);
        let mut free = robot.clone();
        free.limits = None;
        assert!(free.outside_limits(&q).is_empty());
        // A robot file without limits stays valid and serialises without them.
        let text = serde_json::to_string(&free.to_spec()).unwrap();
        assert!(!text.contains("limits"));
    }
}
