//! Several targets (reflectors) on one tool: starting offsets for the targets a robot file
//! does not give.
//!
//! The tool point (target 1) is the robot's tool. The measuring device's frame is fitted to the
//! tool point's rows through the nominal model; in that frame each extra target's rows give its
//! offset in the last link frame in closed form, `t_k = mean_i R_n,i^T (v_i - o_n,i)`, with
//! `v_i` the measured point mapped into the base. The result is a start for the fit, which
//! estimates the offsets with the robot's errors.

use super::kinematics::{Frames, Geometry, frames_into};
use super::objective::{MeasuredValues, Measurements};
use super::rigid::fit_rigid;
use nalgebra::Vector3;

/// Starting offsets of the targets `1..meas.targets()` (0-based) on the nominal `geo` (whose
/// tool point is target 0). `known[k]` holds the offset of target `k + 1` when the robot gives
/// it; those stay as given. `None` when the data cannot place them (1D data, too few rows of the
/// tool point for a frame, or a target without rows).
pub fn starting_offsets(
    geo: &Geometry,
    meas: &Measurements,
    known: &[Option<[f64; 3]>],
) -> Option<Vec<[f64; 3]>> {
    let MeasuredValues::Points(measured) = &meas.values else {
        return None;
    };
    let n = geo.joints;
    let mut f = Frames::with_joints(n);
    let tool_rows: Vec<usize> = (0..meas.points())
        .filter(|&i| meas.target[i] == 0)
        .collect();
    let model: Vec<Vector3<f64>> = tool_rows
        .iter()
        .map(|&i| {
            frames_into(geo, meas.q_row(i), &mut f);
            f.point
        })
        .collect();
    let from: Vec<Vector3<f64>> = tool_rows.iter().map(|&i| measured[i]).collect();
    let fit = fit_rigid(&from, &model).ok()?;
    let (r, t) = (fit.rotation_matrix(), fit.translation_vector());
    let targets = meas.targets();
    let mut sum = vec![Vector3::zeros(); targets];
    let mut count = vec![0usize; targets];
    for i in 0..meas.points() {
        let k = meas.target[i];
        if k == 0 {
            continue;
        }
        frames_into(geo, meas.q_row(i), &mut f);
        let v = r * measured[i] + t;
        sum[k] += f.rots[n].transpose() * (v - f.origins[n]);
        count[k] += 1;
    }
    (1..targets)
        .map(|k| match known.get(k - 1).copied().flatten() {
            Some(v) => Some(v),
            None if count[k] > 0 => {
                let v = sum[k] / count[k] as f64;
                Some([v.x, v.y, v.z])
            }
            None => None,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::kinematics::{frames_into_target, rot_z};
    use crate::calib::robots::find_preset;

    #[test]
    fn offsets_of_extra_targets_are_found_from_a_rotated_shifted_device() {
        let mut robot = find_preset("HP20D").unwrap();
        let truth = [[60.0, 40.0, 150.0], [-70.0, 20.0, 90.0]];
        robot.targets = truth.to_vec();
        let geo = robot.geometry();
        let (r, t) = (rot_z(0.7), Vector3::new(1500.0, -300.0, 200.0));
        let (mut q, mut xyz, mut target) = (Vec::new(), Vec::new(), Vec::new());
        let mut f = Frames::with_joints(6);
        for i in 0..30 {
            let row: Vec<f64> = (0..6)
                .map(|j| ((i * 5 + j * 3) % 13) as f64 * 0.15 - 0.9)
                .collect();
            for k in 0..3 {
                frames_into_target(&geo, &row, k, &mut f);
                let m = r.transpose() * (f.point - t);
                q.extend_from_slice(&row);
                xyz.extend_from_slice(&[m.x, m.y, m.z]);
                target.push(k);
            }
        }
        let meas = Measurements::three_d(6, q, xyz).with_targets(target);
        robot.targets.clear();
        let got = starting_offsets(&robot.geometry(), &meas, &[]).unwrap();
        for (g, w) in got.iter().zip(&truth) {
            for a in 0..3 {
                assert!((g[a] - w[a]).abs() < 1e-6, "{g:?} vs {w:?}");
            }
        }
        // A given offset stays as given.
        let got = starting_offsets(&robot.geometry(), &meas, &[Some([1.0, 2.0, 3.0])]).unwrap();
        assert_eq!(got[0], [1.0, 2.0, 3.0]);
        assert!((got[1][2] - truth[1][2]).abs() < 1e-6);
    }
}
