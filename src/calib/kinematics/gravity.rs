//! The pose-dependent joint errors: compliance under gravity and transmission harmonics.
//!
//! A joint reading `q_i` (rad) becomes the DH angle `theta_i = q_i + offset_i + dtheta_i(q)`:
//!
//! - compliance: `dtheta_i = c_i tau_i(q)`, with `tau_i` the gravity torque about joint `i`'s
//!   axis in N m and `c_i` in rad per N m (deg per kN m at interfaces);
//! - transmission: `dtheta_i += sum_k s_ik sin(k q_i) + c_ik cos(k q_i)`, `k = 1..K`, in rad.
//!
//! `tau_i` comes from lumped masses: `m_j` kg at the centre `r_j` of each link `j >= i` (mm, in
//! the link's DH frame `j`) and the payload (mm, in the tool frame). Gravity is `g G` with `G`
//! the unit direction in the base frame (`-z` unless the robot file says otherwise) and `g` the
//! standard 9.80665 m/s^2. As gravity is one direction, the moment of all distal masses about
//! the axis through `o_{i-1}` along `z_{i-1}` is
//! `tau_i = z_{i-1} . ((S_i - M_i o_{i-1}) x g G) / 1000`, with `M_i = sum m_j` and
//! `S_i = sum m_j r_j`, in one pass from the tip. Without link masses every frame origin
//! `o_1..o_n` holds 1 kg, and `c_i` absorbs the scale. The torques are taken on the rigid
//! geometry (no joint error applied): the error they cause is a ten-thousandth of a radian, and
//! its own effect on the torques is below any tracker's noise.

use super::{Frames, Tool, rot_x, rot_y, rot_z};
use nalgebra::Vector3;

/// Standard gravity, m/s^2.
pub const STANDARD_GRAVITY: f64 = 9.806_65;

/// The masses behind the gravity torques.
#[derive(Debug, Clone, PartialEq)]
pub struct MassModel {
    /// Per link `j` (0-based: the body joint `j` turns, in DH frame `j + 1`): mass (kg) and
    /// centre of gravity (mm). `None`: 1 kg at each frame origin.
    pub links: Option<Vec<(f64, Vector3<f64>)>>,
    /// The payload's mass (kg) and centre of gravity in the tool frame (mm).
    pub payload: Option<(f64, Vector3<f64>)>,
    /// Unit direction of gravity in the base frame.
    pub gravity: Vector3<f64>,
}

impl Default for MassModel {
    fn default() -> Self {
        MassModel {
            links: None,
            payload: None,
            gravity: Vector3::new(0.0, 0.0, -1.0),
        }
    }
}

impl MassModel {
    /// Gravity torques `tau_i` (N m) of the rigid pose in `frames` (tool `tool`) into `out`.
    pub fn torques(&self, frames: &Frames, tool: &Tool, out: &mut [f64]) {
        let n = out.len();
        let force = self.gravity * STANDARD_GRAVITY;
        let (mut mass, mut moment) = (0.0, Vector3::zeros());
        if let Some((m, c)) = self.payload {
            let r_tool = rot_z(tool.rz) * rot_y(tool.ry) * rot_x(tool.rx);
            let at = frames.origins[n]
                + frames.rots[n] * (Vector3::new(tool.x, tool.y, tool.z) + r_tool * c);
            mass += m;
            moment += m * at;
        }
        for i in (0..n).rev() {
            let (m, c) = match &self.links {
                Some(links) => links[i],
                None => (1.0, Vector3::zeros()),
            };
            mass += m;
            moment += m * (frames.origins[i + 1] + frames.rots[i + 1] * c);
            let arm = moment - mass * frames.origins[i];
            out[i] = frames.rots[i].column(2).dot(&arm.cross(&force)) / 1000.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::kinematics::{DhRow, Geometry, frames_into};

    #[test]
    fn a_horizontal_arm_feels_mass_times_lever_and_a_vertical_axis_nothing() {
        // Joint 1 vertical, joint 2 horizontal (alpha1 = 90), link 2 of 500 mm along x.
        let rows = [
            DhRow {
                d: 300.0,
                a: 0.0,
                alpha: std::f64::consts::FRAC_PI_2,
                theta: 0.0,
            },
            DhRow {
                d: 0.0,
                a: 500.0,
                alpha: 0.0,
                theta: 0.0,
            },
        ];
        let geo = Geometry::new(&rows, &Tool::default());
        let mut f = Frames::with_joints(2);
        frames_into(&geo, &[0.0, 0.0], &mut f);
        let model = MassModel {
            links: Some(vec![
                (3.0, Vector3::zeros()),
                (2.0, Vector3::new(-250.0, 0.0, 0.0)),
            ]),
            payload: Some((1.0, Vector3::zeros())),
            gravity: Vector3::new(0.0, 0.0, -1.0),
        };
        let mut tau = [0.0; 2];
        model.torques(&f, &Tool::default(), &mut tau);
        assert!(
            tau[0].abs() < 1e-12,
            "a vertical axis feels no gravity: {}",
            tau[0]
        );
        // Link 2's 2 kg at 0.25 m and the 1 kg payload at 0.5 m: 1 kg m of moment. Gravity
        // along -z pulls the arm (along +x) about +z_1 = -y... so the sign follows z_1.
        let want = (2.0 * 0.25 + 1.0 * 0.5) * STANDARD_GRAVITY;
        assert!((tau[1].abs() - want).abs() < 1e-9, "{} vs {want}", tau[1]);
        let z1 = f.rots[1].column(2);
        let by_hand = z1.dot(&(Vector3::new(1.0, 0.0, 0.0).cross(&Vector3::new(0.0, 0.0, -1.0))));
        assert_eq!(tau[1].signum(), by_hand.signum());
        // Pointing the arm up removes the lever.
        frames_into(&geo, &[0.0, std::f64::consts::FRAC_PI_2], &mut f);
        model.torques(&f, &Tool::default(), &mut tau);
        assert!(tau[1].abs() < 1e-9, "{}", tau[1]);
    }
}
