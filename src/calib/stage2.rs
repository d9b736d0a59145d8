//! Stage 2: identify the chosen error parameters (eqs. 3.10 and 3.13) and report them with their
//! uncertainty. For 1DCAL the encoder is first located with the nominal robot (eqs. 3.14-3.15,
//! from a linear least-squares guess), and confined to the sphere V of §4.3 (centre `p_e0`,
//! radius twice the largest discrepancy, at least `MIN_V_RADIUS`), enforced as its bounding box.
//!
//! Standard errors: for 1DCAL `s^2 H^-1` with `s^2 = SSR / (N - p)`. For 3DCAL the pair
//! distances share the noise of their points, so the sandwich `sigma^2 H^-1 (J^T B)(J^T B)^T H^-1`
//! is used, with `B = dl/dm` and `sigma^2 = SSR / (2M - tr(H^-1 (J^T B)(J^T B)^T))`.

use super::identify::{self, Identifiability};
use super::kinematics::{Geometry, ParamKind};
use super::objective::{Measurements, Objective, Problem, rotation_angles};
use super::params::{BoundSettings, Method, Selection, invisible_reason_for};
use super::robots::Robot;
use super::solve::{self, Bounds, Control, Report, Settings, SolverKind, Termination};
use super::{Error, refuse};
use nalgebra::{DMatrix, Matrix4, Vector3, Vector4};
use std::time::Instant;

/// Smallest radius of the encoder's sphere V, mm.
pub const MIN_V_RADIUS: f64 = 10.0;

/// Everything a Stage 2 solve needs.
#[derive(Debug, Clone)]
pub struct Stage2Input<'a> {
    pub robot: &'a Robot,
    pub meas: &'a Measurements,
    pub selection: &'a Selection,
    pub bounds: &'a BoundSettings,
    pub solver: SolverKind,
    pub settings: Settings,
    /// What 3D data is fitted by (1D data always fits radii).
    pub objective: Objective,
    /// Replace §4.3's "twice the unknowns" rule by the bare minimum (more residuals than
    /// unknowns); for automatic selections that cross-validation has vetted.
    pub relax_points_rule: bool,
}

/// Half-widths of the frame box (positions objective), around the rigid fit at nominal.
pub const FRAME_BOUND_MM: f64 = 1000.0;
pub const FRAME_BOUND_RAD: f64 = 0.5;

/// One estimated parameter in core units.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub kind: ParamKind,
    pub nominal: f64,
    pub delta: f64,
    pub std_error: f64,
    pub at_bound: bool,
}

/// The Stage 2 outcome.
#[derive(Debug, Clone)]
pub struct Stage2Result {
    pub method: Method,
    pub estimates: Vec<Estimate>,
    /// Encoder location and its standard errors (1DCAL).
    pub encoder: Option<(Vector3<f64>, Vector3<f64>, bool)>,
    /// Positions objective: the device frame (x, y, z in mm, rx, ry, rz in radians with
    /// `R = Rz Ry Rx`, mapping measured points into the base frame) and standard errors.
    pub frame: Option<([f64; 6], [f64; 6])>,
    pub objective: Objective,
    pub calibrated: Geometry,
    pub report: Report,
    /// Full correlation matrix over the variables (errors, then encoder).
    pub correlation: Vec<Vec<f64>>,
    pub rms_before: f64,
    pub rms_after: f64,
    pub max_before: f64,
    pub max_after: f64,
    pub point_residuals_before: Vec<f64>,
    pub point_residuals_after: Vec<f64>,
    /// 6D data: the orientation error's RMS and largest (rad) before and after the fit,
    /// `[rms_before, max_before, rms_after, max_after]` (the RMS fields above are positions),
    /// and the rows with an orientation.
    pub orientation: Option<([f64; 4], usize)>,
    /// Estimated measurement noise, mm.
    pub sigma: f64,
    pub residual_count: usize,
    pub elapsed_ms: f64,
}

/// Checks what both stages need: the data's joints match the robot, and there are at least
/// twice as many configurations as unknowns (§4.3).
pub fn check_points(
    robot: &Robot,
    meas: &Measurements,
    selection: &Selection,
) -> Result<(), Error> {
    if meas.joints != robot.joints() {
        return Err(refuse(format!(
            "the data has {} joint columns but robot {} has {} joints",
            meas.joints,
            robot.name,
            robot.joints()
        )));
    }
    let extra = if meas.method() == Method::OneD { 3 } else { 0 };
    let p = selection.len() + extra;
    let n = meas.distinct_poses();
    if n < 2 * p {
        return Err(refuse(format!(
            "too few points: {n} distinct configurations for {p} unknowns{}; at least {} are needed (twice the unknowns, §4.3; repeated readings of one pose count once)",
            if extra > 0 {
                " (including the 3 encoder coordinates)"
            } else {
                ""
            },
            2 * p
        )));
    }
    Ok(())
}

/// The least any fit needs: matching joints, three distinct poses, and more residuals than
/// unknowns (the frame's six included for the positions objective).
pub fn check_minimum(
    robot: &Robot,
    meas: &Measurements,
    selection: &Selection,
    objective: Objective,
) -> Result<(), Error> {
    if meas.joints != robot.joints() {
        return check_points(robot, meas, selection);
    }
    let n = meas.distinct_poses();
    let (residuals, unknowns) = match (meas.method(), objective) {
        (Method::OneD, _) => (n, selection.len() + 3),
        (Method::ThreeD, Objective::Positions) => (3 * n, selection.len() + 6),
        (Method::ThreeD, Objective::Distances) => (n * n.saturating_sub(1) / 2, selection.len()),
    };
    if n < 3 || residuals <= unknowns {
        return Err(refuse(format!(
            "too few points: {n} distinct configurations give {residuals} residuals for {unknowns} unknowns"
        )));
    }
    Ok(())
}

/// Checks that a selection can be identified from this data at all (Stage 2's refusals).
pub fn check_selection(
    robot: &Robot,
    meas: &Measurements,
    selection: &Selection,
) -> Result<(), Error> {
    check_points(robot, meas, selection)?;
    check_visible_for(selection, meas.has_rotations())
}

/// Refuses parameters no distance can see.
pub fn check_visible(selection: &Selection) -> Result<(), Error> {
    check_visible_for(selection, false)
}

/// As `check_visible`, for data that measures orientations too when `oriented`.
pub fn check_visible_for(selection: &Selection, oriented: bool) -> Result<(), Error> {
    for k in &selection.kinds {
        if let Some(why) = invisible_reason_for(*k, oriented) {
            return Err(refuse(format!(
                "{} cannot be identified: {why}. Remove it, or run Stage 1 (--stage assess) to examine it",
                k.name()
            )));
        }
    }
    Ok(())
}

/// Identifiability of `selection` at error vector `x` (errors, then encoder for 1DCAL).
pub fn identifiability(problem: &mut Problem, x: &[f64], kinds: &[ParamKind]) -> Identifiability {
    let dim = problem.dim();
    let mut h = vec![0.0; dim * dim];
    let mut g = vec![0.0; dim];
    problem.normal(x, &mut h, &mut g);
    let protect: Vec<bool> = (0..dim).map(|k| k >= kinds.len()).collect();
    let tool: Vec<bool> = (0..dim)
        .map(|k| k < kinds.len() && kinds[k].is_tool())
        .collect();
    identify::analyze(&h, dim, &protect, &tool)
}

/// Refuses a rank-deficient selection, naming the dependent parameters.
fn check_rank(problem: &mut Problem, x: &[f64], sel: &Selection) -> Result<(), Error> {
    let id = identifiability(problem, x, &sel.kinds);
    let extras = problem.extra_names();
    let name = |k: usize| {
        if k < sel.len() {
            sel.kinds[k].name()
        } else {
            extras[k - sel.len()].to_string()
        }
    };
    if !id.unidentifiable.is_empty() {
        let names: Vec<String> = id.unidentifiable.iter().map(|&k| name(k)).collect();
        return Err(refuse(format!(
            "the data cannot identify {}: the measurements do not change when it does. Remove it or add configurations that move those joints",
            names.join(", ")
        )));
    }
    if let Some(group) = id.dependent_groups.first() {
        let names: Vec<String> = group.iter().map(|&k| name(k)).collect();
        let distinct = problem.measurements().distinct_poses();
        return Err(refuse(format!(
            "the problem is rank-deficient: {} are linearly dependent with this data ({} distinct configurations). Freeze one of them (Stage 1, --stage assess, shows which) or measure more varied configurations",
            names.join(", "),
            distinct
        )));
    }
    Ok(())
}

/// Box bounds for the error variables (and the encoder box around `pe0`).
pub fn variable_bounds(
    selection: &Selection,
    settings: &BoundSettings,
    encoder: Option<(Vector3<f64>, f64)>,
) -> Bounds {
    let mut lower: Vec<f64> = selection
        .kinds
        .iter()
        .map(|k| -settings.half_width(*k))
        .collect();
    let mut upper: Vec<f64> = lower.iter().map(|v| -v).collect();
    if let Some((c, r)) = encoder {
        for k in 0..3 {
            lower.push(c[k] - r);
            upper.push(c[k] + r);
        }
    }
    Bounds { lower, upper }
}

/// The box for `problem`'s variables: Omega, then the encoder's sphere V or the frame's box.
pub fn problem_bounds(
    problem: &Problem,
    selection: &Selection,
    settings: &BoundSettings,
    encoder: Option<(Vector3<f64>, f64)>,
) -> Bounds {
    let mut b = variable_bounds(selection, settings, encoder);
    if problem.objective() == Objective::Positions {
        for k in 0..6 {
            let w = if k < 3 {
                FRAME_BOUND_MM
            } else {
                FRAME_BOUND_RAD
            };
            b.lower.push(-w);
            b.upper.push(w);
        }
    }
    b
}

/// A solved problem: the problem (for summaries), its start, solution and box.
pub struct Fitted {
    pub problem: Problem,
    pub x0: Vec<f64>,
    pub report: Report,
    pub bounds: Bounds,
}

/// Checks, sets up and solves one Stage 2 problem (no summaries or covariance).
pub fn fit(input: &Stage2Input<'_>, control: Control<'_>) -> Result<Fitted, Error> {
    let sel = input.selection;
    if input.relax_points_rule {
        check_minimum(input.robot, input.meas, sel, input.objective)?;
        check_visible_for(sel, input.meas.has_rotations())?;
    } else {
        check_selection(input.robot, input.meas, sel)?;
    }
    let encoder0 = match input.meas.method() {
        Method::OneD => Some(locate_encoder(input.robot, input.meas)?),
        Method::ThreeD => None,
    };
    let mut problem = Problem::new(
        input.robot.geometry(),
        sel.indices.clone(),
        input.meas.clone(),
    )
    .with_objective(input.objective)
    .with_interrupt(control.interrupt());
    let bounds = problem_bounds(&problem, sel, input.bounds, encoder0);
    let mut x0 = vec![0.0; problem.dim()];
    if let Some((c, _)) = encoder0 {
        x0[sel.len()..].copy_from_slice(c.as_slice());
    }
    control.checkpoint()?;
    check_rank(&mut problem, &x0, sel)?;
    control.checkpoint()?;
    let report = solve::solve(
        input.solver,
        &mut problem,
        &x0,
        &bounds,
        &input.settings,
        control,
    );
    if report.termination == Termination::Cancelled {
        control.checkpoint()?;
    }
    Ok(Fitted {
        problem,
        x0,
        report,
        bounds,
    })
}

/// Locates the encoder for the nominal robot (eqs. 3.14-3.15) and the sphere V around it.
pub fn locate_encoder(robot: &Robot, meas: &Measurements) -> Result<(Vector3<f64>, f64), Error> {
    let super::objective::MeasuredValues::Radii(radii) = &meas.values else {
        return Err(refuse("encoder location needs radial (1D) data"));
    };
    let mut probe = Problem::new(robot.geometry(), Vec::new(), meas.clone()).single_threaded();
    let pts = probe.points_at(&[0.0, 0.0, 0.0]);
    // |pe - p|^2 = r^2  =>  -2 p.pe + |pe|^2 = r^2 - |p|^2, linear in (pe, |pe|^2).
    let mut ata = Matrix4::zeros();
    let mut atb = Vector4::zeros();
    for (p, r) in pts.iter().zip(radii) {
        let row = Vector4::new(-2.0 * p.x, -2.0 * p.y, -2.0 * p.z, 1.0);
        ata += row * row.transpose();
        atb += row * (r * r - p.norm_squared());
    }
    let guess = ata
        .cholesky()
        .map(|c| c.solve(&atb))
        .ok_or_else(|| refuse("cannot locate the encoder: the configurations' tool points are (nearly) coplanar or repeated; measure more varied configurations"))?;
    let x0 = [guess[0], guess[1], guess[2]];
    let wide = Bounds {
        lower: x0.iter().map(|v| v - 1e5).collect(),
        upper: x0.iter().map(|v| v + 1e5).collect(),
    };
    let rep = solve::tr::minimize(
        &mut probe,
        &x0,
        &wide,
        &Settings::default(),
        Control::default(),
    );
    let pe0 = Vector3::new(rep.x[0], rep.x[1], rep.x[2]);
    let max_disc = probe
        .residuals(&rep.x)
        .iter()
        .fold(0.0f64, |m, r| m.max(r.abs()));
    Ok((pe0, (2.0 * max_disc).max(MIN_V_RADIUS)))
}

/// Runs Stage 2.
pub fn calibrate(input: &Stage2Input<'_>, control: Control<'_>) -> Result<Stage2Result, Error> {
    let start = Instant::now();
    let sel = input.selection;
    let method = input.meas.method();
    let Fitted {
        mut problem,
        x0,
        report,
        bounds,
    } = fit(input, control)?;
    let before = problem.summary(&x0);
    control.checkpoint()?;
    let after = problem.summary(&report.x);
    let orientation = problem
        .orientation_summary(&x0)
        .zip(problem.orientation_summary(&report.x))
        .map(|(b, a)| ([b.0, b.1, a.0, a.1], input.meas.rotation_count()));
    control.checkpoint()?;
    let (cov, sigma) = covariance(&mut problem, &report.x, report.cost, control)?;
    let at_bound = bounds.at_bound(&report.x);
    let nominal = input.robot.geometry();
    let m = sel.len();
    let estimates = (0..m)
        .map(|k| Estimate {
            kind: sel.kinds[k],
            nominal: nominal.values[sel.indices[k]],
            delta: report.x[k],
            std_error: cov[(k, k)].max(0.0).sqrt(),
            at_bound: at_bound[k],
        })
        .collect();
    let encoder = (method == Method::OneD).then(|| {
        let e = Vector3::new(report.x[m], report.x[m + 1], report.x[m + 2]);
        let s = Vector3::from_fn(|k, _| cov[(m + k, m + k)].max(0.0).sqrt());
        (e, s, at_bound[m..].iter().any(|b| *b))
    });
    let frame = problem.frame_at(&report.x).map(|(r, t)| {
        let a = rotation_angles(&r);
        let se = |k: usize| cov[(m + k, m + k)].max(0.0).sqrt();
        (
            [t.x, t.y, t.z, a[0], a[1], a[2]],
            [se(0), se(1), se(2), se(3), se(4), se(5)],
        )
    });
    let dim = problem.dim();
    let correlation = (0..dim)
        .map(|a| {
            (0..dim)
                .map(|c| {
                    let d = (cov[(a, a)] * cov[(c, c)]).sqrt();
                    if d > 0.0 { cov[(a, c)] / d } else { 0.0 }
                })
                .collect()
        })
        .collect();
    Ok(Stage2Result {
        method,
        estimates,
        encoder,
        frame,
        objective: problem.objective(),
        calibrated: problem.geometry_at(&report.x),
        rms_before: before.rms,
        max_before: before.max_abs,
        rms_after: after.rms,
        max_after: after.max_abs,
        point_residuals_before: before.per_point,
        point_residuals_after: after.per_point,
        residual_count: problem.residual_count(),
        orientation,
        report,
        correlation,
        sigma,
        elapsed_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

/// Covariance of the variables at the solution, and the noise estimate (mm).
/// `(J^T B)(J^T B)^T` is accumulated point by point (`Problem::jtb_gram`): no dim x 3N matrix
/// is formed, so a large Stage 2 needs O(dim^2) here, not O(dim N).
fn covariance(
    problem: &mut Problem,
    x: &[f64],
    cost: f64,
    control: Control<'_>,
) -> Result<(DMatrix<f64>, f64), Error> {
    let dim = problem.dim();
    let mut h = vec![0.0; dim * dim];
    let mut g = vec![0.0; dim];
    problem.normal(x, &mut h, &mut g);
    control.checkpoint()?;
    let hm = DMatrix::from_row_slice(dim, dim, &h);
    let Some(hinv) = pseudo_inverse(&hm) else {
        return Ok((DMatrix::from_element(dim, dim, f64::NAN), f64::NAN));
    };
    let ssr = 2.0 * cost;
    let gram = problem.jtb_gram(x);
    control.checkpoint()?;
    Ok(match gram {
        Some(c) => {
            let c = DMatrix::from_row_slice(dim, dim, &c);
            let m = problem.residual_count() as f64;
            let dof = 2.0 * m - (&hinv * &c).trace();
            let sigma2 = if dof > 0.0 { ssr / dof } else { f64::NAN };
            (&hinv * c * &hinv * sigma2, sigma2.sqrt())
        }
        None => {
            let dof = problem.residual_count() as f64 - dim as f64;
            let s2 = if dof > 0.0 { ssr / dof } else { f64::NAN };
            (hinv * s2, s2.sqrt())
        }
    })
}

fn pseudo_inverse(h: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let d: Vec<f64> = (0..h.nrows()).map(|k| h[(k, k)].max(0.0).sqrt()).collect();
    if d.contains(&0.0) {
        return None;
    }
    let scaled = DMatrix::from_fn(h.nrows(), h.ncols(), |a, c| h[(a, c)] / (d[a] * d[c]));
    let inv = scaled.try_inverse()?;
    Some(DMatrix::from_fn(h.nrows(), h.ncols(), |a, c| {
        inv[(a, c)] / (d[a] * d[c])
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::params::ModelKind;
    use crate::calib::robots::find_preset;
    use crate::calib::synth::{SimSpec, simulate};

    #[test]
    fn the_point_by_point_gram_matches_j_t_b_times_its_transpose() {
        let robot = find_preset("HP20D").unwrap();
        let mut spec = SimSpec::new(Method::ThreeD, 60, 0.05, 4);
        spec.validation_points = 0;
        let s = simulate(&robot, &spec).unwrap();
        // Repeated readings too: their pairs are no residuals.
        let mut q = s.calibration.q.clone();
        let mut v = s.calibration.values.clone();
        q.extend_from_slice(&s.calibration.q[..12]);
        v.extend(s.calibration.values[..6].iter().map(|x| x + 0.01));
        let meas = Measurements::three_d(6, q, v);
        let sel = crate::calib::params::build_model(&robot, ModelKind::DhMinus, true).selection;
        let mut p = Problem::new(robot.geometry(), sel.indices.clone(), meas);
        let x: Vec<f64> = (0..sel.len()).map(|k| 1e-3 * (k as f64 - 3.0)).collect();
        let dim = p.dim();
        let jtb = p.jt_b(&x).unwrap();
        let jtb = DMatrix::from_row_slice(dim, jtb.len() / dim, &jtb);
        let want = &jtb * jtb.transpose();
        let got = DMatrix::from_row_slice(dim, dim, &p.jtb_gram(&x).unwrap());
        let scale = want.abs().max();
        assert!(
            (&got - &want).abs().max() <= 1e-10 * scale,
            "{got} vs {want}"
        );
    }
}
