//! Whole-file checks of a parsed dataset: enough rows, targets that fit the data, and units
//! that look right (radians read as degrees, metres as millimetres).

use super::options::{AngleUnit, LengthUnit, ParseOptions};
use super::{Dataset, DatasetError, MIN_ROWS, err};
use crate::calib::params::Method;

pub(super) fn check_whole(data: &Dataset, opts: &ParseOptions) -> Result<(), DatasetError> {
    let n = data.points();
    if n < MIN_ROWS {
        return Err(err(
            None,
            None,
            format!(
                "too few points: {n} data rows, at least {MIN_ROWS} are needed (and twice the number of parameters to calibrate)"
            ),
        ));
    }
    let targets = data.target_labels().len();
    if data.target.is_some() && data.kind == Method::OneD && targets > 1 {
        return Err(err(
            None,
            None,
            format!(
                "the target column names {targets} targets, but radial (1D) data measures one point, the cable's end: several targets need 3D data (x,y,z)"
            ),
        ));
    }
    if targets > crate::calib::kinematics::MAX_TARGETS {
        return Err(err(
            None,
            None,
            format!(
                "the target column names {targets} targets; at most {} are accepted",
                crate::calib::kinematics::MAX_TARGETS
            ),
        ));
    }
    let max_q = data.q_deg.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if opts.angle_unit == AngleUnit::Deg && n >= 5 && max_q <= std::f64::consts::TAU + 1e-9 {
        return Err(err(
            None,
            None,
            format!(
                "every joint reading lies within +-{max_q:.3}: these look like radians, but degrees are expected (give the angle unit rad: --angle-unit rad, API angle_unit=rad)"
            ),
        ));
    }
    let max_v = data.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if opts.length_unit == LengthUnit::M && max_v > 100_000.0 {
        return Err(err(
            None,
            None,
            format!(
                "read as metres, the largest x,y,z or r value is {:.0} m: is the file in millimetres? (give the length unit mm)",
                max_v / 1000.0
            ),
        ));
    }
    if opts.length_unit == LengthUnit::Mm && max_v < 5.0 {
        let cols = if data.kind == Method::ThreeD {
            "x,y,z"
        } else {
            "r"
        };
        return Err(err(
            None,
            None,
            format!(
                "every {cols} value is below 5 (largest {max_v}): these look like metres, but millimetres are expected (give the length unit m: --length-unit m, API length_unit=m)"
            ),
        ));
    }
    Ok(())
}
