//! Exports of a finished calibration: the DH table, a URDF (`urdf`), and home-position pulses.
//!
//! The DH table lists every geometry entry in user units (mm, degrees) with its nominal value,
//! calibrated value and `delta = calibrated - nominal`; `DhTable::to_robot_spec` turns it back
//! into a robot file. The CSV is one line per parameter (`d1, a1, alpha1, theta1, ..., tool_rz`).
//!
//! Home-position corrections (the ABS data of §1, Table 2.3 resolutions): for axis `i` with
//! `P_i` pulses per revolution and offset change `dtheta_i = theta_i(calibrated) - theta_i(nominal)`,
//! `pulses_i = round(dtheta_i / 360 deg * P_i)`. Sign: with the calibrated model the arm stands at
//! DH angle `q_i + theta_i + dtheta_i` when the controller reads `q_i`, so the controller's reading
//! must grow by `dtheta_i`: add `pulses_i` to the axis reading, i.e. subtract it from the stored
//! home-position (zero) encoder count, for encoders whose count increases with the joint angle
//! (flip it where the controller's axis direction is reversed). Only the joint offsets can be
//! carried this way; changed lengths and twists need target correction (`correct`).

pub mod urdf;

pub use urdf::to_urdf;

use super::kinematics::{Geometry, ParamKind};
use super::robots::{DhRowSpec, RobotSpec, TargetSpec, ToolSpec};
use serde::{Deserialize, Serialize};

/// A refusal of export input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExportError {
    #[error("the calibrated geometry has {got} joints but the nominal one has {expected}")]
    Joints { got: usize, expected: usize },
    #[error("pulses_per_rev has {got} entries but the robot has {expected} joints")]
    PulseAxes { got: usize, expected: usize },
    #[error("pulses_per_rev of axis {0} must be a positive number")]
    PulseValue(usize),
    #[error("the home-position correction of axis {0} is not a finite number of pulses")]
    NonFinite(usize),
}

/// One geometry entry: name, unit, and nominal / calibrated / delta in that unit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ParamRow {
    pub parameter: String,
    /// `"mm"`, `"deg"`, or `"deg/kNm"` for a compliance.
    pub unit: String,
    pub nominal: f64,
    pub calibrated: f64,
    pub delta: f64,
}

/// One DH row in user units (mm, degrees; `theta` is the joint offset), with the deltas.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct DhTableRow {
    pub joint: usize,
    pub d: f64,
    pub a: f64,
    pub alpha: f64,
    pub theta: f64,
    pub delta_d: f64,
    pub delta_a: f64,
    pub delta_alpha: f64,
    pub delta_theta: f64,
}

/// The calibrated DH table: joint rows, the tool, and every entry as a `ParamRow` (the
/// `json` export, `DhTableDoc` in the API document).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[schema(as = DhTableDoc)]
pub struct DhTable {
    pub robot: String,
    pub joints: Vec<DhTableRow>,
    /// The calibrated tool (mm, degrees).
    pub tool: ToolSpec,
    /// The calibrated offsets of extra targets (mm), when the data had several.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub targets: Vec<TargetSpec>,
    /// The geometric entries: joints, tool, extra targets.
    pub parameters: Vec<ParamRow>,
    /// Why this table is not the whole model, when the calibration found pose-dependent terms.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub geometry_only: Option<String>,
    /// The pose-dependent terms (compliance in deg/kNm, harmonics in deg) that are not zero:
    /// they are not part of the DH table.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub nongeometric: Vec<ParamRow>,
}

/// Builds the table of `calibrated` against `nominal`.
pub fn dh_table(
    robot: &str,
    nominal: &Geometry,
    calibrated: &Geometry,
) -> Result<DhTable, ExportError> {
    check_joints(nominal, calibrated)?;
    let n = nominal.joints;
    let row = |idx: usize| {
        let kind = ParamKind::from_index(idx, n);
        let (nom, cal) = (nominal.values[idx], calibrated.values[idx]);
        ParamRow {
            parameter: kind.name(),
            unit: kind.unit().into(),
            nominal: kind.to_user(nom),
            calibrated: kind.to_user(cal),
            delta: kind.to_user(cal - nom),
        }
    };
    // The geometry (joints, tool, extra targets); the pose-dependent terms apart.
    let (geometric, nongeo): (Vec<usize>, Vec<usize>) =
        (0..nominal.len()).partition(|&idx| !ParamKind::from_index(idx, n).is_nongeometric());
    let parameters: Vec<ParamRow> = geometric.into_iter().map(row).collect();
    let nongeometric: Vec<ParamRow> = nongeo
        .into_iter()
        .filter(|&idx| nominal.values[idx] != 0.0 || calibrated.values[idx] != 0.0)
        .map(row)
        .collect();
    let joints = (0..n)
        .map(|i| {
            let p = &parameters[4 * i..4 * i + 4];
            DhTableRow {
                joint: i + 1,
                d: p[0].calibrated,
                a: p[1].calibrated,
                alpha: p[2].calibrated,
                theta: p[3].calibrated,
                delta_d: p[0].delta,
                delta_a: p[1].delta,
                delta_alpha: p[2].delta,
                delta_theta: p[3].delta,
            }
        })
        .collect();
    let t: Vec<f64> = parameters[4 * n..].iter().map(|p| p.calibrated).collect();
    let targets = t[6..]
        .chunks_exact(3)
        .map(|c| TargetSpec {
            x: c[0],
            y: c[1],
            z: c[2],
        })
        .collect();
    let tool = ToolSpec {
        x: t[0],
        y: t[1],
        z: t[2],
        rx: t[3],
        ry: t[4],
        rz: t[5],
    };
    Ok(DhTable {
        robot: robot.to_string(),
        joints,
        tool,
        targets,
        parameters,
        geometry_only: (!nongeometric.is_empty()).then(|| GEOMETRY_ONLY.to_string()),
        nongeometric,
    })
}

/// What the DH table and URDF say when the calibration also found pose-dependent terms.
pub const GEOMETRY_ONLY: &str = "this table carries the geometry only: the calibration also \
    found pose-dependent joint errors (compliance, transmission harmonics; listed under \
    nongeometric) that no DH table or URDF can hold. A controller loaded with this geometry \
    misses by what those terms move; to reach the whole model's accuracy, compensate targets \
    through kincal correct (or POST /api/jobs/{id}/correct), which uses every term.";

fn check_joints(nominal: &Geometry, calibrated: &Geometry) -> Result<(), ExportError> {
    if nominal.joints != calibrated.joints || nominal.len() != calibrated.len() {
        return Err(ExportError::Joints {
            got: calibrated.joints,
            expected: nominal.joints,
        });
    }
    Ok(())
}

impl DhTable {
    /// CSV text: `parameter,unit,nominal,calibrated,delta`, one line per geometric entry, full
    /// precision; a first line `# ...` says when the model has terms the table cannot hold.
    pub fn to_csv(&self) -> String {
        let mut out = String::new();
        if let Some(why) = &self.geometry_only {
            out.push_str(&format!("# {why}\n"));
        }
        out.push_str("parameter,unit,nominal,calibrated,delta\n");
        for p in &self.parameters {
            out.push_str(&format!(
                "{},{},{},{},{}\n",
                p.parameter, p.unit, p.nominal, p.calibrated, p.delta
            ));
        }
        out
    }

    /// The calibrated robot as a robot file (loadable with `RobotSpec::to_robot`).
    pub fn to_robot_spec(&self, pulses_per_rev: Option<Vec<f64>>) -> RobotSpec {
        RobotSpec {
            name: self.robot.clone(),
            joints: self
                .joints
                .iter()
                .map(|r| DhRowSpec {
                    d: r.d,
                    a: r.a,
                    alpha: r.alpha,
                    theta: r.theta,
                })
                .collect(),
            tool: self.tool.clone(),
            targets: self.targets.clone(),
            pulses_per_rev,
            limits: None,
            masses: None,
            payload: None,
            gravity: None,
            nongeometric: self
                .nongeometric
                .iter()
                .filter(|p| p.calibrated != 0.0)
                .map(|p| (p.parameter.clone(), p.calibrated))
                .collect(),
        }
    }
}

/// The sign convention of `PulseCorrection::pulses`, as named in the output.
pub const PULSE_CONVENTION: &str = "pulses_i = round(dtheta_i / 360 deg * pulses_per_rev_i), \
    dtheta_i = calibrated - nominal joint offset; add pulses_i to the axis reading (subtract it \
    from the stored home-position encoder count) for encoders counting up with the joint angle";

/// The home-position correction of one axis.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PulseCorrection {
    pub axis: usize,
    pub delta_theta_deg: f64,
    pub pulses_per_rev: f64,
    pub pulses: i64,
    /// `dtheta_i` minus what `pulses` carries (at most half a pulse), degrees.
    pub residual_deg: f64,
}

/// Home-position corrections of every axis, with the convention they follow.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PulseExport {
    pub axes: Vec<PulseCorrection>,
    pub convention: &'static str,
}

/// Encoder pulses per axis for the offset changes of `calibrated` over `nominal`.
pub fn home_pulses(
    nominal: &Geometry,
    calibrated: &Geometry,
    pulses_per_rev: &[f64],
) -> Result<PulseExport, ExportError> {
    check_joints(nominal, calibrated)?;
    let n = nominal.joints;
    if pulses_per_rev.len() != n {
        return Err(ExportError::PulseAxes {
            got: pulses_per_rev.len(),
            expected: n,
        });
    }
    let mut axes = Vec::with_capacity(n);
    for (i, &ppr) in pulses_per_rev.iter().enumerate() {
        if !(ppr.is_finite() && ppr > 0.0) {
            return Err(ExportError::PulseValue(i + 1));
        }
        let k = ParamKind::Theta(i).index(n);
        let delta = calibrated.values[k] - nominal.values[k];
        let exact = delta / std::f64::consts::TAU * ppr;
        if !exact.is_finite() || exact.abs() > 1e15 {
            return Err(ExportError::NonFinite(i + 1));
        }
        let pulses = exact.round();
        axes.push(PulseCorrection {
            axis: i + 1,
            delta_theta_deg: delta.to_degrees(),
            pulses_per_rev: ppr,
            pulses: pulses as i64,
            residual_deg: (exact - pulses) / ppr * 360.0,
        });
    }
    Ok(PulseExport {
        axes,
        convention: PULSE_CONVENTION,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::robots::{MH5_HI_PULSES, find_preset};

    #[test]
    fn the_table_lists_calibrated_values_and_deltas_in_user_units() {
        let robot = find_preset("HP20D").unwrap();
        let nominal = robot.geometry();
        let mut cal = nominal.clone();
        cal.values[ParamKind::A(1).index(6)] += 0.971;
        cal.values[ParamKind::Theta(2).index(6)] += 1.001f64.to_radians();
        let t = dh_table("HP20D", &nominal, &cal).unwrap();
        assert!(
            (t.joints[1].a - 760.971).abs() < 1e-9 && (t.joints[1].delta_a - 0.971).abs() < 1e-9
        );
        assert!((t.joints[1].theta - 90.0).abs() < 1e-9);
        assert!((t.joints[2].delta_theta - 1.001).abs() < 1e-12);
        assert!((t.tool.z - 70.079).abs() < 1e-12);
        let csv = t.to_csv();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 1 + 6 * 4 + 6);
        assert_eq!(lines[0], "parameter,unit,nominal,calibrated,delta");
        assert!(lines[6].starts_with("a2,mm,760,760.971"), "{}", lines[6]);
        let back = t.to_robot_spec(None).to_robot().unwrap().geometry();
        let worst = (0..back.len())
            .map(|k| (back.values[k] - cal.values[k]).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-12, "{worst}");
        let mut short = nominal.clone();
        short.joints = 5;
        assert!(dh_table("x", &nominal, &short).is_err());
    }

    #[test]
    fn pulses_reproduce_a_simulated_home_offset_to_one_pulse() {
        let robot = find_preset("MH5-Hi").unwrap();
        let nominal = robot.geometry();
        let offsets: [i64; 6] = [0, -4_321, 1_234, 987, -55_000, 7];
        let mut cal = nominal.clone();
        for (i, &k) in offsets.iter().enumerate() {
            let jitter = 0.3 * if i % 2 == 0 { 1.0 } else { -1.0 };
            cal.values[4 * i + 3] += (k as f64 + jitter) / MH5_HI_PULSES[i] * std::f64::consts::TAU;
        }
        let out = home_pulses(&nominal, &cal, &MH5_HI_PULSES).unwrap();
        for (a, &k) in out.axes.iter().zip(&offsets) {
            assert_eq!(a.pulses, k, "axis {}", a.axis);
            assert!(a.residual_deg.abs() <= 0.5 / a.pulses_per_rev * 360.0 + 1e-15);
        }
        assert!(out.convention.contains("round"));
        assert_eq!(
            home_pulses(&nominal, &cal, &MH5_HI_PULSES[..5]),
            Err(ExportError::PulseAxes {
                got: 5,
                expected: 6
            })
        );
        let mut bad = MH5_HI_PULSES;
        bad[2] = 0.0;
        assert_eq!(
            home_pulses(&nominal, &cal, &bad),
            Err(ExportError::PulseValue(3))
        );
    }
}
