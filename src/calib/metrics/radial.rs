//! 1D validation: radial residuals and the "deviation" metric of §4.2 (Table 4.6).
//!
//! A model predicts the radius `r_hat_i = |p_e - p_i|` from the encoder location `p_e` to the tool
//! point `p_i`; the residual is `res_i = r_hat_i - r_i`. §4.2 commands one position with varied
//! orientations (rows sharing a `group`), whose radii a perfect robot keeps equal; its deviation is
//! "the maximum discrepancy among the recorded radial measurements". For a model on fixed data
//! this is the spread of what the model does not explain:
//! `deviation_g = max_{i in g} res_i - min_{i in g} res_i`, and `deviation = max_g deviation_g`.
//! If the rows were commanded through a nominal controller the nominal `r_hat_i` of a group agree,
//! so the nominal deviation equals the spread of the measured radii (`measured_spread`).
//! Each model gets its own encoder location, fitted to the validation data: a linear solution
//! of `2 p_i . p_e - |p_e|^2 = |p_i|^2 - r_i^2` (or a seed) refined by Gauss-Newton on eq. (3.11).

use super::align::{check_q, model_points};
use super::per_test::TestStats;
use super::{IMPROVEMENT_FORMULA, MetricsError, group_rows, improvement_percent, rms};
use crate::calib::kinematics::Geometry;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// The deviation formula, as named in the output.
pub const DEVIATION_FORMULA: &str = "deviation = max over groups of (max - min of r_hat_i - r_i \
    over the group's rows), r_hat_i = |p_e - p_i| of the model, r_i measured";

/// Deviation of one group of rows sharing a commanded position (mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = GroupDeviationDoc)]
pub struct GroupDeviation {
    pub group: String,
    pub rows: usize,
    pub deviation: f64,
    /// `max - min` of the measured radii alone.
    pub measured_spread: f64,
}

/// Radial validation of one model (mm).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = Radial1dDoc)]
pub struct Radial1d {
    pub encoder: [f64; 3],
    /// `r_hat_i - r_i`, in input order.
    pub residuals: Vec<f64>,
    pub rms: f64,
    pub mean: f64,
    pub mean_abs: f64,
    pub max_abs: f64,
    /// Groups with at least two rows.
    pub groups: Vec<GroupDeviation>,
    /// The largest group deviation, `None` without groups.
    pub deviation: Option<f64>,
    pub deviation_formula: String,
}

/// Improvement percents of the radial figures, calibrated over nominal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = Improvement1dDoc)]
pub struct Improvement1d {
    pub deviation: Option<f64>,
    pub rms: Option<f64>,
    pub max_abs: Option<f64>,
    pub formula: String,
}

/// 1D validation: the nominal and calibrated models side by side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[schema(as = Validation1dDoc)]
pub struct Validation1d {
    pub points: usize,
    pub nominal: Radial1d,
    pub calibrated: Radial1d,
    pub improvement: Improvement1d,
    /// One entry per value of the data's `test` column (`per_test`, run by the caller).
    #[serde(default)]
    pub per_test: Vec<TestStats>,
}

/// Radial residuals and deviation of `geo` with a given encoder location (`q` row-major radians).
pub fn radial_metrics(
    geo: &Geometry,
    encoder: &Vector3<f64>,
    q: &[f64],
    radii: &[f64],
    groups: Option<&[String]>,
) -> Result<Radial1d, MetricsError> {
    check_q(q, geo.joints, radii.len())?;
    check_labels(groups, radii.len())?;
    let pts = model_points(geo, q);
    Ok(radial_from_points(
        &pts,
        encoder,
        radii,
        groups.unwrap_or(&[]),
    ))
}

fn check_labels(groups: Option<&[String]>, rows: usize) -> Result<(), MetricsError> {
    match groups {
        Some(g) if g.len() != rows => Err(MetricsError::Length {
            what: "the group labels",
            got: g.len(),
            expected: rows,
        }),
        _ => Ok(()),
    }
}

fn radial_from_points(
    pts: &[Vector3<f64>],
    encoder: &Vector3<f64>,
    radii: &[f64],
    labels: &[String],
) -> Radial1d {
    let res: Vec<f64> = pts
        .iter()
        .zip(radii)
        .map(|(p, r)| (encoder - p).norm() - r)
        .collect();
    let n = res.len().max(1) as f64;
    let spread = |rows: &[usize], v: &dyn Fn(usize) -> f64| {
        let (lo, hi) = rows
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &i| {
                (lo.min(v(i)), hi.max(v(i)))
            });
        hi - lo
    };
    let groups: Vec<GroupDeviation> = group_rows(labels)
        .into_iter()
        .filter(|(_, rows)| rows.len() >= 2)
        .map(|(group, rows)| GroupDeviation {
            deviation: spread(&rows, &|i| res[i]),
            measured_spread: spread(&rows, &|i| radii[i]),
            rows: rows.len(),
            group,
        })
        .collect();
    Radial1d {
        encoder: [encoder.x, encoder.y, encoder.z],
        rms: rms(res.iter().copied()),
        mean: res.iter().sum::<f64>() / n,
        mean_abs: res.iter().map(|v| v.abs()).sum::<f64>() / n,
        max_abs: res.iter().fold(0.0, |m, v| m.max(v.abs())),
        deviation: groups.iter().map(|g| g.deviation).reduce(f64::max),
        groups,
        residuals: res,
        deviation_formula: DEVIATION_FORMULA.into(),
    }
}

/// Least-squares encoder location for tool points and measured radii: the linear solution (or
/// `seed`) refined by damped Gauss-Newton on `|p_e - p_i| - r_i`.
pub fn fit_encoder(
    points: &[Vector3<f64>],
    radii: &[f64],
    seed: Option<Vector3<f64>>,
) -> Result<Vector3<f64>, MetricsError> {
    if points.len() != radii.len() {
        return Err(MetricsError::Length {
            what: "the radii",
            got: radii.len(),
            expected: points.len(),
        });
    }
    if points.len() < 4 {
        return Err(MetricsError::TooFew {
            what: "locating the encoder",
            need: 4,
            got: points.len(),
        });
    }
    if !radii.iter().all(|r| r.is_finite()) {
        return Err(MetricsError::NonFinite("the radii"));
    }
    let start = match seed {
        Some(s) => s,
        None => linear_encoder(points, radii)?,
    };
    Ok(refine_encoder(points, radii, start))
}

/// Solves `2 (p_i - c) . x - s = |p_i - c|^2 - r_i^2` for `x = p_e - c`, `s = |x|^2` (c: centroid).
fn linear_encoder(points: &[Vector3<f64>], radii: &[f64]) -> Result<Vector3<f64>, MetricsError> {
    let n = points.len();
    let c = points.iter().sum::<Vector3<f64>>() / n as f64;
    let mut a = DMatrix::zeros(n, 4);
    let mut b = DVector::zeros(n);
    for (i, (p, r)) in points.iter().zip(radii).enumerate() {
        let d = p - c;
        a.row_mut(i)
            .copy_from_slice(&[2.0 * d.x, 2.0 * d.y, 2.0 * d.z, -1.0]);
        b[i] = d.norm_squared() - r * r;
    }
    let x = a
        .svd(true, true)
        .solve(&b, 1e-12)
        .map_err(|_| MetricsError::NonFinite("the tool points"))?;
    Ok(c + Vector3::new(x[0], x[1], x[2]))
}

fn encoder_cost(points: &[Vector3<f64>], radii: &[f64], e: &Vector3<f64>) -> f64 {
    points
        .iter()
        .zip(radii)
        .map(|(p, r)| ((e - p).norm() - r).powi(2))
        .sum()
}

fn refine_encoder(points: &[Vector3<f64>], radii: &[f64], start: Vector3<f64>) -> Vector3<f64> {
    let (mut e, mut cost, mut mu) = (start, encoder_cost(points, radii, &start), 1e-6);
    for _ in 0..100 {
        let (mut h, mut g) = (Matrix3::zeros(), Vector3::zeros());
        for (p, r) in points.iter().zip(radii) {
            let d = e - p;
            let u = d / d.norm().max(1e-300);
            h += u * u.transpose();
            g += u * (d.norm() - r);
        }
        let damped = h + Matrix3::from_diagonal_element(mu * h.trace().max(1e-300));
        let Some(step) = damped.cholesky().map(|c| c.solve(&(-g))) else {
            mu *= 10.0;
            continue;
        };
        let trial = e + step;
        let c = encoder_cost(points, radii, &trial);
        if c <= cost {
            let done = step.norm() <= 1e-13 * (1.0 + e.norm());
            (e, cost, mu) = (trial, c, (mu * 0.1).max(1e-12));
            if done {
                break;
            }
        } else {
            mu *= 10.0;
        }
    }
    e
}

/// Validates both models on held-out 1D data, each with its own fitted encoder (started from
/// `seed`, e.g. the calibration's estimate, or from the linear solution when `None`).
pub fn validate_1d(
    nominal: &Geometry,
    calibrated: &Geometry,
    q: &[f64],
    radii: &[f64],
    groups: Option<&[String]>,
    seed: Option<Vector3<f64>>,
) -> Result<Validation1d, MetricsError> {
    check_q(q, nominal.joints, radii.len())?;
    check_labels(groups, radii.len())?;
    let side = |geo: &Geometry| -> Result<Radial1d, MetricsError> {
        let pts = model_points(geo, q);
        let e = fit_encoder(&pts, radii, seed)?;
        Ok(radial_from_points(&pts, &e, radii, groups.unwrap_or(&[])))
    };
    let (n, c) = (side(nominal)?, side(calibrated)?);
    let improvement = Improvement1d {
        deviation: n
            .deviation
            .zip(c.deviation)
            .and_then(|(b, a)| improvement_percent(b, a)),
        rms: improvement_percent(n.rms, c.rms),
        max_abs: improvement_percent(n.max_abs, c.max_abs),
        formula: IMPROVEMENT_FORMULA.into(),
    };
    Ok(Validation1d {
        points: radii.len(),
        nominal: n,
        calibrated: c,
        improvement,
        per_test: Vec::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::robots::find_preset;

    #[test]
    fn deviation_matches_a_hand_computed_example() {
        // Five points 10 mm from the encoder at the origin, measured 10.5, 9.8, 10.0 (group A)
        // and 10.0, 10.3 (group B): residuals -0.5, 0.2, 0, 0, -0.3. A spreads 0.2 - (-0.5) = 0.7,
        // B 0 - (-0.3) = 0.3, so the deviation is 0.7; rms = sqrt(0.38 / 5) = 0.2757,
        // mean = -0.6 / 5 = -0.12, mean |res| = 1.0 / 5 = 0.2, max |res| = 0.5.
        let v = |x: f64, y: f64, z: f64| Vector3::new(x, y, z);
        let pts = [
            v(10., 0., 0.),
            v(0., 10., 0.),
            v(0., 0., 10.),
            v(6., 8., 0.),
            v(0., 6., 8.),
        ];
        let radii = [10.5, 9.8, 10.0, 10.0, 10.3];
        let labels = ["A", "A", "A", "B", "B"].map(String::from);
        let r = radial_from_points(&pts, &Vector3::zeros(), &radii, &labels);
        let near = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(near(r.deviation.unwrap(), 0.7), "{:?}", r.deviation);
        assert!(near(r.groups[0].deviation, 0.7) && near(r.groups[1].deviation, 0.3));
        assert!(near(r.groups[0].measured_spread, 0.7));
        assert!(near(r.rms, 0.076f64.sqrt()) && near(r.mean, -0.12));
        assert!(near(r.mean_abs, 0.2) && near(r.max_abs, 0.5));
    }

    fn sample() -> (
        Geometry,
        Geometry,
        Vec<f64>,
        Vec<f64>,
        Vec<String>,
        Vector3<f64>,
    ) {
        let nominal = find_preset("MH6").unwrap().geometry();
        let mut truth = nominal.clone();
        truth.values[1] -= 1.86;
        truth.values[4 * 4 + 3] -= 0.915f64.to_radians();
        let q: Vec<f64> = (0..24 * 6)
            .map(|k| ((k * 29 % 23) as f64 / 23.0 - 0.5) * 1.4)
            .collect();
        let e = Vector3::new(900.0, -400.0, 150.0);
        let radii = model_points(&truth, &q)
            .iter()
            .map(|p| (e - p).norm())
            .collect();
        let groups = (0..24).map(|i| format!("g{}", i / 4)).collect();
        (nominal, truth, q, radii, groups, e)
    }

    #[test]
    fn the_encoder_is_recovered_from_noise_free_radii_with_or_without_a_seed() {
        let (_, truth, q, radii, _, e) = sample();
        let pts = model_points(&truth, &q);
        let free = fit_encoder(&pts, &radii, None).unwrap();
        assert!((free - e).norm() < 1e-8, "{free}");
        let seeded = fit_encoder(&pts, &radii, Some(e + Vector3::new(30.0, -20.0, 10.0))).unwrap();
        assert!((seeded - e).norm() < 1e-8, "{seeded}");
        assert!(fit_encoder(&pts[..3], &radii[..3], None).is_err());
    }

    #[test]
    fn validate_1d_shows_the_true_model_near_zero_and_the_nominal_far_off() {
        let (nominal, truth, q, radii, groups, _) = sample();
        let v = validate_1d(&nominal, &truth, &q, &radii, Some(&groups), None).unwrap();
        assert!(v.calibrated.deviation.unwrap() < 1e-7 && v.calibrated.max_abs < 1e-7);
        assert!(
            v.nominal.deviation.unwrap() > 0.1,
            "{:?}",
            v.nominal.deviation
        );
        assert!(v.improvement.deviation.unwrap() > 99.9);
        assert!(validate_1d(&nominal, &truth, &q, &radii, Some(&groups[1..]), None).is_err());
    }
}
