//! The candidate parameter sets of the automatic choice (see the parent module): the
//! structural models DH(-)(-) and DH(-) with the tool (its angles too on data with
//! orientations) (for 1D data the part of each the radial
//! Jacobian identifies), for 3D data the identifiable set of the full DH model and the nested
//! sets along its pivot order, and the nominal robot. For 3D data the structural and
//! identifiable sets come again with the pose-dependent joint errors (`nongeometric_terms`):
//! with compliance, with harmonics, and with both, each reduced by the rank analysis to the
//! part the data identifies. Cross-validation then decides whether the data holds them.

use crate::calib::Error;
use crate::calib::identify;
use crate::calib::kinematics::{DEFAULT_HARMONICS, ParamKind};
use crate::calib::objective::{Measurements, Objective, Problem};
use crate::calib::params::{Method, ModelKind, Selection, build_model_for, visible_model_for};
use crate::calib::robots::Robot;
use crate::calib::solve::Control;
use crate::calib::stage2;

/// Adds `sel` to `out` unless a candidate with the same parameters is there.
fn push_unique(out: &mut Vec<(String, Selection)>, name: String, sel: Selection) {
    let key = |s: &Selection| {
        let mut k = s.indices.clone();
        k.sort_unstable();
        k
    };
    let k = key(&sel);
    if !out.iter().any(|(_, s)| key(s) == k) {
        out.push((name, sel));
    }
}

/// The candidate parameter sets, deduplicated: the structural models, then (3D) the sets the
/// rank analysis and the pivot order draw from the data, then the nominal robot.
pub(super) fn candidates(
    robot: &Robot,
    meas: &Measurements,
    control: Control<'_>,
) -> Result<Vec<(String, Selection)>, Error> {
    let n = robot.joints();
    let mut out: Vec<(String, Selection)> = Vec::new();
    // 1D: the encoder located for the nominal robot, where every rank analysis is taken.
    let encoder = match meas.method() {
        Method::OneD => Some(stage2::locate_encoder(robot, meas)?.0),
        Method::ThreeD => None,
    };
    for (name, kind) in [
        ("dh--", ModelKind::DhMinusMinus),
        ("dh-", ModelKind::DhMinus),
    ] {
        let sel = build_model_for(robot, kind, true, meas.has_rotations()).selection;
        let sel = match encoder {
            // The radial data may not see all of a structural model: keep what it identifies.
            Some(_) => identifiable_part(robot, meas, &sel, encoder, control)?.0,
            None => sel,
        };
        if !sel.is_empty() {
            push_unique(&mut out, name.into(), sel);
        }
    }
    if encoder.is_none() {
        let drawn = data_drawn(robot, meas, control)?;
        let bases: Vec<(String, Selection)> =
            out.iter().cloned().chain(drawn.first().cloned()).collect();
        for (name, sel) in drawn {
            push_unique(&mut out, name, sel);
        }
        for (name, sel) in with_joint_errors(robot, meas, &bases, control)? {
            push_unique(&mut out, name, sel);
        }
    }
    out.push(("nominal".into(), Selection::new(Vec::new(), n)));
    Ok(out)
}

/// The pose-dependent terms a candidate may add: the compliance of every joint whose gravity
/// torque varies over the data (a vertical first axis feels none), and the harmonics
/// `1..DEFAULT_HARMONICS` of every joint whose readings span `k` quarter turns for order `k`.
pub(super) fn nongeometric_terms(robot: &Robot, meas: &Measurements) -> [Vec<ParamKind>; 2] {
    let n = robot.joints();
    let geo = robot.geometry();
    let (mut sum, mut sq) = (vec![0.0; n], vec![0.0; n]);
    let mut tau = vec![0.0; n];
    let mut scratch = crate::calib::kinematics::Frames::with_joints(n);
    for i in 0..meas.points() {
        geo.torques_with(meas.q_row(i), &mut scratch, &mut tau);
        for j in 0..n {
            sum[j] += tau[j];
            sq[j] += tau[j] * tau[j];
        }
    }
    let rows = meas.points().max(1) as f64;
    let spread: Vec<f64> = (0..n)
        .map(|j| (sq[j] / rows - (sum[j] / rows).powi(2)).max(0.0).sqrt())
        .collect();
    let most = spread.iter().copied().fold(0.0, f64::max);
    let compliance = (0..n)
        .filter(|&j| most > 0.0 && spread[j] > 1e-3 * most)
        .map(ParamKind::Compliance)
        .collect();
    let span = joint_spans(meas, n);
    let harmonics = (0..n)
        .flat_map(|joint| {
            let orders = ((span[joint] / HARMONIC_SPAN).floor() as usize).min(DEFAULT_HARMONICS);
            (1..=orders).flat_map(move |order| {
                [false, true].map(|cos| ParamKind::Harmonic { joint, order, cos })
            })
        })
        .collect();
    [compliance, harmonics]
}

/// The span of joint readings a harmonic of order `k` needs, `k` times this (a quarter turn of
/// the harmonic's argument): over less, `sin(k q)` and `cos(k q)` are nearly a constant and a
/// slope, the joint's offset and a scale, and a fit of them says nothing about the rest of the
/// turn, where it would be used.
const HARMONIC_SPAN: f64 = std::f64::consts::FRAC_PI_2;

/// Each joint's span of readings over the data (rad).
fn joint_spans(meas: &Measurements, n: usize) -> Vec<f64> {
    let (mut lo, mut hi) = (vec![f64::INFINITY; n], vec![f64::NEG_INFINITY; n]);
    for i in 0..meas.points() {
        for (j, q) in meas.q_row(i).iter().enumerate() {
            lo[j] = lo[j].min(*q);
            hi[j] = hi[j].max(*q);
        }
    }
    (0..n).map(|j| (hi[j] - lo[j]).max(0.0)).collect()
}

/// Each of `bases` with compliance, with harmonics and with both (`+c`, `+h`, `+ch` after its
/// name), reduced by the rank analysis to the part the data identifies.
fn with_joint_errors(
    robot: &Robot,
    meas: &Measurements,
    bases: &[(String, Selection)],
    control: Control<'_>,
) -> Result<Vec<(String, Selection)>, Error> {
    let [compliance, harmonics] = nongeometric_terms(robot, meas);
    let both: Vec<ParamKind> = compliance.iter().chain(&harmonics).copied().collect();
    let mut out = Vec::new();
    for (name, base) in bases {
        for (tag, terms) in [("c", &compliance), ("h", &harmonics), ("ch", &both)] {
            if terms.is_empty() {
                continue;
            }
            let kinds: Vec<ParamKind> = base.kinds.iter().chain(terms.iter()).copied().collect();
            let sel = Selection::new(kinds, robot.joints());
            let part = identifiable_part(robot, meas, &sel, None, control)?.0;
            if part.kinds.iter().any(|k| k.is_nongeometric()) {
                out.push((format!("{name}+{tag}"), part));
            }
        }
    }
    Ok(out)
}

/// The rank analysis of `sel` at nominal (with the encoder at `encoder` for 1D data): the
/// recommended (full-rank) part of `sel`, the problem it was taken on, and the start point.
fn identifiable_part(
    robot: &Robot,
    meas: &Measurements,
    sel: &Selection,
    encoder: Option<nalgebra::Vector3<f64>>,
    control: Control<'_>,
) -> Result<(Selection, Problem, Vec<f64>), Error> {
    let objective = match meas.method() {
        Method::ThreeD => Objective::Positions,
        Method::OneD => Objective::Distances,
    };
    let mut problem = Problem::new(robot.geometry(), sel.indices.clone(), meas.clone())
        .with_objective(objective)
        .with_interrupt(control.interrupt());
    let mut x0 = vec![0.0; problem.dim()];
    if let Some(c) = encoder {
        x0[sel.len()..].copy_from_slice(c.as_slice());
    }
    control.checkpoint()?;
    let id = stage2::identifiability(&mut problem, &x0, &sel.kinds);
    control.checkpoint()?;
    let kinds = id
        .recommended
        .iter()
        .filter(|&&k| k < sel.len())
        .map(|&k| sel.kinds[k])
        .collect();
    Ok((Selection::new(kinds, robot.joints()), problem, x0))
}

/// 3D only: the identifiable set of the full continuous model (less what no distance can see)
/// and the nested sets along its pivot order, largest share of the residual first.
fn data_drawn(
    robot: &Robot,
    meas: &Measurements,
    control: Control<'_>,
) -> Result<Vec<(String, Selection)>, Error> {
    let n = robot.joints();
    let full = visible_model_for(robot, ModelKind::Dh, meas.has_rotations());
    let (ident, mut problem, x0) = identifiable_part(robot, meas, &full, None, control)?;
    let recommended: Vec<usize> = ident
        .kinds
        .iter()
        .filter_map(|k| full.kinds.iter().position(|f| f == k))
        .collect();
    let dim = problem.dim();
    let (mut h, mut g) = (vec![0.0; dim * dim], vec![0.0; dim]);
    problem.normal(&x0, &mut h, &mut g);
    let forced: Vec<usize> = (full.len()..dim).collect();
    let order = identify::pivot_order(&h, &g, dim, &forced, &recommended);
    let kinds_of = |idx: &[usize]| Selection::new(idx.iter().map(|&k| full.kinds[k]).collect(), n);
    let mut out = vec![("identifiable".to_string(), ident.clone())];
    for k in 1..order.len() {
        let mut prefix = order[..k].to_vec();
        prefix.sort_unstable();
        out.push((format!("pivot-{k}"), kinds_of(&prefix)));
    }
    Ok(out)
}
