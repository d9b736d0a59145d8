//! Orientation columns of 3D data (6D measurements): the measured tool frame of a row, as Euler
//! angles `rx, ry, rz` or as a unit quaternion `qw, qx, qy, qz`.
//!
//! Euler angles are in the file's angle unit, by default `R = Rz(rz) Ry(ry) Rx(rx)` (`zyx`, the
//! convention of the tool's `tool_rx, tool_ry, tool_rz`); `EulerOrder::Xyz` reads
//! `R = Rx(rx) Ry(ry) Rz(rz)` and `EulerOrder::Zyz` reads the columns as the first z, the y and
//! the second z angle, `R = Rz(rx) Ry(ry) Rz(rz)`. A quaternion must have unit norm within
//! `QUAT_TOLERANCE`; it is normalised. Whatever the columns, a dataset keeps each orientation as
//! a unit quaternion `[w, x, y, z]` (no loss at gimbal lock). A row has all its orientation cells or none (then it measures the
//! position only); a row with some of them is refused.

use super::options::AngleUnit;
use super::{Cell, DatasetError, LayoutError};
use crate::calib::kinematics::{rot_x, rot_y, rot_z};
use crate::calib::params::Method;
use nalgebra::{Matrix3, Quaternion, UnitQuaternion};
use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// The orientation column names: Euler angles, then the quaternion.
pub const ORIENTATION_COLUMNS: [&str; 7] = ["rx", "ry", "rz", "qw", "qx", "qy", "qz"];

/// Largest accepted `| |q| - 1 |` of a quaternion.
pub const QUAT_TOLERANCE: f64 = 1e-3;

/// How the three Euler columns compose a rotation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, Hash)]
#[serde(rename_all = "lowercase")]
pub enum EulerOrder {
    /// `R = Rz(rz) Ry(ry) Rx(rx)`, the tool's convention.
    #[default]
    Zyx,
    /// `R = Rx(rx) Ry(ry) Rz(rz)`.
    Xyz,
    /// `R = Rz(rx) Ry(ry) Rz(rz)`: the columns hold the first z, the y and the second z angle.
    Zyz,
}

/// An Euler order that names nothing kincal knows.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown Euler convention '{0}': use zyx, xyz or zyz")]
pub struct EulerError(pub String);

impl EulerOrder {
    /// The words `from_str` takes (in any case).
    pub const WORDS: &[&str] = &["zyx", "xyz", "zyz"];

    pub fn as_str(self) -> &'static str {
        match self {
            EulerOrder::Zyx => "zyx",
            EulerOrder::Xyz => "xyz",
            EulerOrder::Zyz => "zyz",
        }
    }

    /// The rotation of the three column values `a` (radians).
    pub fn matrix(self, a: [f64; 3]) -> Matrix3<f64> {
        match self {
            EulerOrder::Zyx => rot_z(a[2]) * rot_y(a[1]) * rot_x(a[0]),
            EulerOrder::Xyz => rot_x(a[0]) * rot_y(a[1]) * rot_z(a[2]),
            EulerOrder::Zyz => rot_z(a[0]) * rot_y(a[1]) * rot_z(a[2]),
        }
    }
}

impl FromStr for EulerOrder {
    type Err = EulerError;
    fn from_str(s: &str) -> Result<Self, EulerError> {
        match s.trim().to_ascii_lowercase().as_str() {
            "zyx" => Ok(EulerOrder::Zyx),
            "xyz" => Ok(EulerOrder::Xyz),
            "zyz" => Ok(EulerOrder::Zyz),
            _ => Err(EulerError(s.to_owned())),
        }
    }
}

/// Where a file's orientation columns are (indices into the names).
#[derive(Debug, Clone, Copy)]
pub(super) enum Columns {
    Euler([usize; 3]),
    Quaternion([usize; 4]),
}

impl Columns {
    fn indices(&self) -> &[usize] {
        match self {
            Columns::Euler(c) => c,
            Columns::Quaternion(c) => c,
        }
    }
}

/// The orientation columns of `names`, if any: all of one set, on 3D data.
pub(super) fn columns(names: &[String], kind: Method) -> Result<Option<Columns>, LayoutError> {
    let find = |n: &str| names.iter().position(|h| h == n);
    let set = |ns: &[&str]| -> Result<Option<Vec<usize>>, LayoutError> {
        let found: Vec<Option<usize>> = ns.iter().map(|n| find(n)).collect();
        let Some(&Some(at)) = found.iter().find(|c| c.is_some()) else {
            return Ok(None);
        };
        let missing: Vec<&str> = ns
            .iter()
            .zip(&found)
            .filter(|(_, c)| c.is_none())
            .map(|(n, _)| *n)
            .collect();
        if !missing.is_empty() {
            return Err(LayoutError(
                Some(at),
                format!(
                    "missing orientation column {}: an orientation needs all of {}",
                    missing.join(", "),
                    ns.join(", ")
                ),
            ));
        }
        Ok(Some(found.into_iter().flatten().collect()))
    };
    let (euler, quat) = (set(&["rx", "ry", "rz"])?, set(&["qw", "qx", "qy", "qz"])?);
    let cols = match (euler, quat) {
        (Some(_), Some(q)) => {
            return Err(LayoutError(
                Some(q[0]),
                "a file has either Euler angles rx,ry,rz or a quaternion qw,qx,qy,qz, not both"
                    .into(),
            ));
        }
        (Some(e), None) => Columns::Euler([e[0], e[1], e[2]]),
        (None, Some(q)) => Columns::Quaternion([q[0], q[1], q[2], q[3]]),
        (None, None) => return Ok(None),
    };
    if kind == Method::OneD {
        return Err(LayoutError(
            Some(cols.indices()[0]),
            "orientation columns need 3D data (x,y,z): radial (1D) data measures no orientation"
                .into(),
        ));
    }
    Ok(Some(cols))
}

/// The orientation of one row as a unit quaternion `[w, x, y, z]`, `None` when all its orientation cells
/// are empty; `cell(c)` gives the cell of column `c`.
pub(super) fn read<'a>(
    cols: Columns,
    names: &[String],
    unit: AngleUnit,
    euler: EulerOrder,
    cell: impl Fn(usize) -> Cell<'a>,
) -> Result<Option<[f64; 4]>, DatasetError> {
    let idx = cols.indices();
    let cells: Vec<Cell> = idx.iter().map(|&c| cell(c)).collect();
    let empty: Vec<bool> = cells.iter().map(|c| c.text.trim().is_empty()).collect();
    if empty.iter().all(|&e| e) {
        return Ok(None);
    }
    if let Some(k) = empty.iter().position(|&e| e) {
        let given = idx[empty.iter().position(|&e| !e).unwrap_or(0)];
        return Err(cells[k].error(format!(
            "'{}' is empty though '{}' is given: a row has all of its orientation columns or none",
            names[idx[k]], names[given]
        )));
    }
    let mut v = Vec::with_capacity(4);
    for (c, &i) in cells.iter().zip(idx) {
        v.push(c.number(&names[i], 1.0, "")?);
    }
    let q = match cols {
        Columns::Euler(_) => {
            let mut a = [0.0; 3];
            for (k, (c, val)) in cells.iter().zip(&v).enumerate() {
                let deg = unit.to_deg(*val);
                if deg.abs() > 720.0 {
                    return Err(c.error(format!(
                        "orientation angle {deg} deg is beyond +-720 deg: is the angle unit right (deg or rad)?"
                    )));
                }
                a[k] = deg.to_radians();
            }
            let r = nalgebra::Rotation3::from_matrix_unchecked(euler.matrix(a));
            UnitQuaternion::from_rotation_matrix(&r)
        }
        Columns::Quaternion(_) => {
            let q = Quaternion::new(v[0], v[1], v[2], v[3]);
            let norm = q.norm();
            if (norm - 1.0).abs() > QUAT_TOLERANCE {
                return Err(cells[0].error(format!(
                    "the quaternion qw,qx,qy,qz has norm {norm:.6}, not 1 (within {QUAT_TOLERANCE})"
                )));
            }
            UnitQuaternion::from_quaternion(q)
        }
    };
    Ok(Some([q.w, q.i, q.j, q.k]))
}

/// The rotation of a stored unit quaternion `[w, x, y, z]`.
pub fn rotation_of(q: &[f64; 4]) -> Matrix3<f64> {
    UnitQuaternion::new_unchecked(Quaternion::new(q[0], q[1], q[2], q[3]))
        .to_rotation_matrix()
        .into_inner()
}

/// The CSV cells of one row's orientation (`qw, qx, qy, qz`, empty when the row has none).
pub(super) fn csv_cells(o: &Option<[f64; 4]>) -> [String; 4] {
    match o {
        Some(a) => a.map(|v| v.to_string()),
        None => Default::default(),
    }
}
