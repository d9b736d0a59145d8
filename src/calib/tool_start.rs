//! A starting tool rotation from 6D data, in closed form (the tool's angles may be far from the
//! robot file's: a triad of reflectors or a probe mounted at any angle).
//!
//! The measured points `m_i` fitted rigidly onto the nominal model's `p_i` give the device
//! frame's rotation `R0` (`p ~ R0 m + t0`). Each row's measured frame `M_i` then says the tool's
//! rotation is `T_i = R_n(q_i)^T R0 M_i`; the start is the rotation nearest to their sum
//! (`S = U D V^T`, `T = U diag(1, 1, det(U V^T)) V^T`), the chordal mean.

use super::kinematics::{Frames, Geometry, frames_with};
use super::objective::{MeasuredValues, Measurements};
use super::rigid::fit_rigid;
use nalgebra::{Matrix3, Vector3};

/// The starting tool rotation (`R = Rz(rz) Ry(ry) Rx(rx)` of the tool) from the measured frames
/// of `meas` on the nominal `geo`; `None` without measured frames or without a rigid fit.
pub fn starting_tool_rotation(geo: &Geometry, meas: &Measurements) -> Option<Matrix3<f64>> {
    let MeasuredValues::Points(m) = &meas.values else {
        return None;
    };
    if !meas.has_rotations() {
        return None;
    }
    let mut f = Frames::with_joints(geo.joints);
    let mut pts: Vec<Vector3<f64>> = Vec::with_capacity(m.len());
    let mut rn: Vec<Matrix3<f64>> = Vec::with_capacity(m.len());
    for i in 0..meas.points() {
        frames_with(geo, meas.q_row(i), None, meas.target[i], &mut f);
        pts.push(f.point);
        rn.push(f.rots[geo.joints]);
    }
    let r0 = fit_rigid(m, &pts).ok()?.rotation_matrix();
    let sum: Matrix3<f64> = (0..meas.points())
        .filter_map(|i| meas.rotation[i].map(|mi| rn[i].transpose() * r0 * mi))
        .sum();
    let svd = sum.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let d = (u * vt).determinant().signum();
    Some(u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * vt)
}
