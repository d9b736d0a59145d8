//! The candidate parameter sets of the automatic choice (see the parent module): the
//! structural models DH(-)(-) and DH(-) with the tool (for 1D data the part of each the radial
//! Jacobian identifies), for 3D data the identifiable set of the full DH model and the nested
//! sets along its pivot order, and the nominal robot.

use crate::calib::Error;
use crate::calib::identify;
use crate::calib::objective::{Measurements, Objective, Problem};
use crate::calib::params::{Method, ModelKind, Selection, build_model, visible_model};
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
        let sel = build_model(robot, kind, true).selection;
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
        for (name, sel) in data_drawn(robot, meas, control)? {
            push_unique(&mut out, name, sel);
        }
    }
    out.push(("nominal".into(), Selection::new(Vec::new(), n)));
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
    let full = visible_model(robot, ModelKind::Dh);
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
