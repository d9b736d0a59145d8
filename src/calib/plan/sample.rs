//! Candidate and validation poses (uniform in the joint limits, kept when the tool point is in
//! the workspace box) and the 1D encoder proposal: a grid around the candidates' tool points,
//! away from the robot's column and from every tool point, each location scored by a greedy
//! design.

use super::predict::Linear;
use super::{ENCODER_CLEARANCE_MM, ENCODER_SEARCH_CANDIDATES, PlanSpec, greedy};
use crate::calib::{Error, refuse};
use nalgebra::{DMatrix, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// Draws `count` poses uniformly in the limits whose tool point is in the box (if any).
pub fn sample(
    lin: &Linear,
    spec: &PlanSpec,
    count: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<f64>, Error> {
    let n = lin.geometry.joints;
    let tries = count.saturating_mul(200).max(10_000);
    let mut out = Vec::with_capacity(count * n);
    let mut q = vec![0.0; n];
    for t in 0..tries {
        if out.len() == count * n {
            break;
        }
        for (v, [lo, hi]) in q.iter_mut().zip(&spec.limits) {
            *v = rng.gen_range(*lo..=*hi);
        }
        if let Some(b) = &spec.workspace {
            let p = crate::calib::kinematics::tool_point(&lin.geometry, &q);
            if (0..3).any(|k| p[k] < b[k][0] || p[k] > b[k][1]) {
                if t + 1 == tries {
                    break;
                }
                continue;
            }
        }
        out.extend_from_slice(&q);
    }
    if out.len() < count * n {
        return Err(refuse(format!(
            "only {} of {tries} random poses within the joint limits put the tool point inside the workspace box (needed {count}); widen the box or the limits",
            out.len() / n
        )));
    }
    Ok(out)
}

/// Encoder locations to compare: a grid around the candidates' tool points, away from the
/// robot's column (the base axis) and from every tool point.
fn encoder_grid(pts: &[Vector3<f64>]) -> Vec<Vector3<f64>> {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in pts {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let span = hi - lo;
    let steps = [5usize, 5, 3];
    let mut out = Vec::new();
    for i in 0..steps[0] {
        for j in 0..steps[1] {
            for k in 0..steps[2] {
                let f = |a: usize, s: usize| a as f64 / (s - 1) as f64;
                let e = Vector3::new(
                    lo.x - 0.2 * span.x + 1.4 * span.x * f(i, steps[0]),
                    lo.y - 0.2 * span.y + 1.4 * span.y * f(j, steps[1]),
                    lo.z + span.z * f(k, steps[2]),
                );
                let column = (e.x * e.x + e.y * e.y).sqrt() < ENCODER_CLEARANCE_MM;
                let near = pts.iter().any(|p| (p - e).norm() < ENCODER_CLEARANCE_MM);
                if !column && !near {
                    out.push(e);
                }
            }
        }
    }
    out
}

/// Proposes the encoder location whose greedy design of `n` poses predicts the least error.
pub fn propose_encoder(
    lin: &Linear,
    cand_q: &[f64],
    w: &DMatrix<f64>,
    n: usize,
) -> Result<Vector3<f64>, Error> {
    let joints = lin.geometry.joints;
    let sub = (cand_q.len() / joints).min(ENCODER_SEARCH_CANDIDATES);
    let sub_q = &cand_q[..sub * joints];
    let (pts, _) = lin.points(sub_q);
    let grid = encoder_grid(&pts);
    let score = |e: &Vector3<f64>| {
        let l = Linear {
            encoder: Some(*e),
            ..lin.clone()
        };
        greedy(&l, sub_q, w, n.min(sub / 2)).map_or(f64::INFINITY, |(_, c)| c)
    };
    grid.par_iter()
        .map(|e| (score(e), *e))
        .filter(|(s, _)| s.is_finite())
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, e)| e)
        .ok_or_else(|| {
            refuse("no encoder location around the workspace gives an identifiable design; give one with --encoder")
        })
}
