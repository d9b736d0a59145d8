//! Synthetic robots and measurements with known errors. The "true" robot is the nominal plus
//! error deltas (default: the dissertation's estimates, Tables 4.1, 4.3, 4.6), optionally with
//! unmodeled errors in frozen parameters (twists, zero-valued lengths). 3D data are the true tool
//! points seen from a random measuring frame; 1D data are distances to a random encoder about
//! 45 cm beside the base (§2.2). Noise is Gaussian with the given standard deviation (mm, per
//! axis for 3D, radial for 1D). Everything is drawn from one seeded ChaCha RNG.

use super::kinematics::{Geometry, ParamKind, rot_y, rot_z, tool_point};
use super::params::{Method, ModelKind, build_model};
use super::robots::{Robot, reference_estimates};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// What to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSpec {
    pub method: Method,
    pub points: usize,
    pub validation_points: usize,
    /// Measurement noise standard deviation, mm.
    pub noise: f64,
    pub seed: u64,
    /// True errors as `(parameter, delta)` in core units; `None` for the default.
    pub errors: Option<Vec<(ParamKind, f64)>>,
    /// Standard deviation of unmodeled twist errors (radians) and zero-length errors (mm).
    pub unmodeled: Option<(f64, f64)>,
    /// Half-range of the random joint angles, radians, within the robot's limits (see
    /// [`joint_window`]).
    pub joint_range: f64,
}

impl SimSpec {
    pub fn new(method: Method, points: usize, noise: f64, seed: u64) -> Self {
        SimSpec {
            method,
            points,
            validation_points: 30,
            noise,
            seed,
            errors: None,
            unmodeled: None,
            joint_range: 75f64.to_radians(),
        }
    }
}

/// One simulated set of rows: joint angles (radians) and the measurements.
#[derive(Debug, Clone, PartialEq)]
pub struct SimRows {
    pub q: Vec<f64>,
    /// `x,y,z` per row (3D) or `r` per row (1D), mm.
    pub values: Vec<f64>,
}

/// A simulation: calibration and validation rows and the truth behind them.
#[derive(Debug, Clone, PartialEq)]
pub struct Simulation {
    pub calibration: SimRows,
    pub validation: SimRows,
    pub truth: Geometry,
    /// The error deltas applied (core units), including unmodeled ones.
    pub errors: Vec<(ParamKind, f64)>,
    /// Measuring frame (3D): `m = R p + t`.
    pub frame: Option<(Matrix3<f64>, Vector3<f64>)>,
    /// Encoder location in the robot base frame (1D).
    pub encoder: Option<Vector3<f64>>,
}

/// The default true errors of a robot: the dissertation's Stage 2 estimates for presets, or
/// random errors within half the "repaired" bounds on the DH(-) model for any other robot.
pub fn default_errors(robot: &Robot, rng: &mut impl Rng) -> Vec<(ParamKind, f64)> {
    let geo = robot.geometry();
    if let Some(table) = reference_estimates(&robot.name) {
        return table
            .iter()
            .filter_map(|(name, v)| {
                let k = ParamKind::parse(name, robot.joints())?;
                let delta = if k.is_angle() {
                    v.to_radians()
                } else {
                    k.from_user(*v) - geo.values[k.index(robot.joints())]
                };
                Some((k, delta))
            })
            .collect();
    }
    let model = build_model(robot, ModelKind::DhMinus, false);
    model
        .selection
        .kinds
        .iter()
        .map(|&k| {
            let w = if k.is_angle() {
                1.5f64.to_radians()
            } else {
                1.0
            };
            (k, rng.gen_range(-w..w))
        })
        .collect()
}

/// The nominal geometry plus the dissertation's errors for a preset (Tables 4.1, 4.3, 4.6).
pub fn reference_truth(robot: &Robot) -> Option<Geometry> {
    reference_estimates(&robot.name)?;
    let mut g = robot.geometry();
    let mut unused = ChaCha8Rng::seed_from_u64(0);
    for (k, d) in default_errors(robot, &mut unused) {
        g.values[k.index(robot.joints())] += d;
    }
    Some(g)
}

fn unmodeled_errors(
    robot: &Robot,
    (twist, length): (f64, f64),
    rng: &mut impl Rng,
) -> Vec<(ParamKind, f64)> {
    let geo = robot.geometry();
    let mut out = Vec::new();
    for i in 0..robot.joints() {
        let row = geo.row(i);
        if twist > 0.0 {
            out.push((
                ParamKind::Alpha(i),
                Normal::new(0.0, twist).unwrap().sample(rng),
            ));
        }
        if length > 0.0 && i > 0 {
            let n = Normal::new(0.0, length).unwrap();
            if row.d.abs() < 1e-9 {
                out.push((ParamKind::D(i), n.sample(rng)));
            }
            if row.a.abs() < 1e-9 {
                out.push((ParamKind::A(i), n.sample(rng)));
            }
        }
    }
    out
}

fn random_rotation(rng: &mut impl Rng) -> Matrix3<f64> {
    let a = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
    let b = rng.gen_range(-1.0f64..1.0).acos();
    let c = rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI);
    rot_z(a) * rot_y(b) * rot_z(c)
}

/// Where joint `i`'s random readings are drawn (radians): `[-range, range]` within the robot's
/// limits, so that no simulated row is one the robot could not reach. When the two do not
/// overlap (limits far from zero), the window of width `2 range` at the limits' centre, within
/// the limits.
pub fn joint_window(limits: Option<&[[f64; 2]]>, i: usize, range: f64) -> [f64; 2] {
    let Some([lo, hi]) = limits.and_then(|l| l.get(i)).copied() else {
        return [-range, range];
    };
    let (a, b) = (lo.max(-range), hi.min(range));
    if a < b {
        return [a, b];
    }
    let mid = 0.5 * (lo + hi);
    [lo.max(mid - range), hi.min(mid + range)]
}

fn random_q(windows: &[[f64; 2]], rng: &mut impl Rng) -> Vec<f64> {
    windows
        .iter()
        .map(|&[a, b]| if a < b { rng.gen_range(a..b) } else { a })
        .collect()
}

/// A refusal of a simulation's settings.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("simulate at least 3 points, not {0}")]
    TooFewPoints(usize),
    #[error("noise must be a non-negative number of mm, got {0}")]
    Noise(f64),
}

/// A 3D device frame `m = R p + t`.
type Frame = (Matrix3<f64>, Vector3<f64>);

/// A random device for `method`: the 3D frame (a random rotation, a translation within 2 m),
/// or the 1D encoder (beside the robot, on either side).
fn random_device(method: Method, rng: &mut ChaCha8Rng) -> (Option<Frame>, Option<Vector3<f64>>) {
    match method {
        Method::ThreeD => {
            let r = random_rotation(rng);
            let t = Vector3::from_fn(|_, _| rng.gen_range(-2000.0..2000.0));
            (Some((r, t)), None)
        }
        Method::OneD => {
            let side = if rng.gen_bool(0.5) { 1.0 } else { -1.0 };
            let e = Vector3::new(
                rng.gen_range(-300.0..300.0),
                side * rng.gen_range(450.0..650.0),
                rng.gen_range(-150.0..150.0),
            );
            (None, Some(e))
        }
    }
}

/// Runs the simulation for `robot`.
pub fn simulate(robot: &Robot, spec: &SimSpec) -> Result<Simulation, SimError> {
    if spec.points < 3 {
        return Err(SimError::TooFewPoints(spec.points));
    }
    if !(spec.noise.is_finite() && spec.noise >= 0.0) {
        return Err(SimError::Noise(spec.noise));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let mut errors = match &spec.errors {
        Some(e) => e.clone(),
        None => default_errors(robot, &mut rng),
    };
    if let Some(u) = spec.unmodeled {
        errors.extend(unmodeled_errors(robot, u, &mut rng));
    }
    let n = robot.joints();
    let mut truth = robot.geometry();
    for (k, d) in &errors {
        truth.values[k.index(n)] += d;
    }
    let noise =
        Normal::new(0.0, spec.noise.max(1e-300)).map_err(|_| SimError::Noise(spec.noise))?;
    let draw = |rng: &mut ChaCha8Rng| {
        if spec.noise > 0.0 {
            noise.sample(rng)
        } else {
            0.0
        }
    };
    let (frame, encoder) = random_device(spec.method, &mut rng);
    let windows: Vec<[f64; 2]> = (0..n)
        .map(|i| joint_window(robot.limits.as_deref(), i, spec.joint_range))
        .collect();
    let rows = |count: usize, rng: &mut ChaCha8Rng| {
        let mut out = SimRows {
            q: Vec::with_capacity(count * n),
            values: Vec::new(),
        };
        for _ in 0..count {
            let q = random_q(&windows, rng);
            let p = tool_point(&truth, &q);
            match (frame, encoder) {
                (Some((r, t)), _) => {
                    let m = r * p + t;
                    for k in 0..3 {
                        out.values.push(m[k] + draw(rng));
                    }
                }
                (_, Some(e)) => out.values.push((p - e).norm() + draw(rng)),
                _ => unreachable!("one of frame or encoder is set"),
            }
            out.q.extend(q);
        }
        out
    };
    let calibration = rows(spec.points, &mut rng);
    let validation = rows(spec.validation_points, &mut rng);
    Ok(Simulation {
        calibration,
        validation,
        truth,
        errors,
        frame,
        encoder,
    })
}

/// How the simulated device sees the true tool point: a 3D frame `m = R p + t`, or the radial
/// distance to an encoder (mm, base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Device {
    Frame(Matrix3<f64>, Vector3<f64>),
    Encoder(Vector3<f64>),
}

/// Measurements of the robot `truth` at given poses `q` (row-major, radians): `x,y,z` per pose
/// (3D) or `r` per pose (1D), with Gaussian noise of standard deviation `noise` mm (per axis or
/// radial), drawn from `rng`. For planned poses (`calib::plan`).
pub fn measure_at(
    truth: &Geometry,
    q: &[f64],
    device: Device,
    noise: f64,
    rng: &mut impl Rng,
) -> Vec<f64> {
    let n = truth.joints;
    let normal = Normal::new(0.0, noise.max(1e-300)).expect("a finite noise");
    let draw = |rng: &mut _| if noise > 0.0 { normal.sample(rng) } else { 0.0 };
    let mut out = Vec::new();
    for qi in q.chunks_exact(n) {
        let p = tool_point(truth, qi);
        match device {
            Device::Frame(r, t) => {
                let m = r * p + t;
                for k in 0..3 {
                    out.push(m[k] + draw(rng));
                }
            }
            Device::Encoder(e) => out.push((p - e).norm() + draw(rng)),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::robots::find_preset;

    #[test]
    fn simulated_joints_stay_within_the_robots_limits() {
        for name in ["HP20D", "MH5-Hi", "MH6"] {
            let robot = find_preset(name).unwrap();
            let lim = robot.limits.clone().expect("the presets have limits");
            for method in [Method::ThreeD, Method::OneD] {
                let mut spec = SimSpec::new(method, 2000, 0.02, 7);
                spec.validation_points = 2000;
                let sim = simulate(&robot, &spec).unwrap();
                assert!(
                    robot.outside_limits(&sim.calibration.q).is_empty(),
                    "{name}"
                );
                assert!(robot.outside_limits(&sim.validation.q).is_empty(), "{name}");
                // Every joint still spans its window (no joint is pinned to one value).
                let n = robot.joints();
                for i in 0..n {
                    let [a, b] = joint_window(Some(&lim), i, spec.joint_range);
                    let qi = sim.calibration.q.iter().skip(i).step_by(n);
                    let (lo, hi) = qi.fold((f64::MAX, f64::MIN), |(l, h), &v| (l.min(v), h.max(v)));
                    assert!(lo - a < 0.05 && b - hi < 0.05, "{name} joint {}", i + 1);
                }
            }
        }
    }

    #[test]
    fn a_window_outside_zero_is_centred_on_the_limits() {
        let lim = [[100f64.to_radians(), 200f64.to_radians()]];
        let [a, b] = joint_window(Some(&lim), 0, 30f64.to_radians());
        assert!((a.to_degrees() - 120.0).abs() < 1e-9 && (b.to_degrees() - 180.0).abs() < 1e-9);
        assert_eq!(joint_window(None, 0, 1.0), [-1.0, 1.0]);
    }
}
