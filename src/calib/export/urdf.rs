//! A URDF of a (calibrated) DH robot whose forward kinematics equals kincal's.
//!
//! A URDF joint moves its child link by `T(origin xyz) R(origin rpy) R(axis, q)`, and its axis
//! passes through the child frame's origin, so a DH frame `i` (whose origin sits off axis `i`
//! when `a_i != 0`) cannot be a revolute joint's child. Each DH transform
//! `A_i = Rz(q_i + theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)` is therefore split in two joints:
//! - `joint_i`, revolute: parent `frame_{i-1}` (`base_link` for `i = 1`), child `link_i`,
//!   origin `xyz = 0, rpy = (0, 0, theta_i)`, axis `z`; `Rz(theta_i) Rz(q_i) = Rz(q_i + theta_i)`;
//! - `frame_i_fixed`, fixed: parent `link_i`, child `frame_i`, origin `xyz = (a_i, 0, d_i)`,
//!   `rpy = (alpha_i, 0, 0)`, since `Tz(d) Tx(a) Rx(alpha) = T(a, 0, d) Rx(alpha)`.
//!
//! So `base_link` and `frame_1..frame_n` are exactly the DH frames (`frame_n` is the flange), and
//! every rpy is a single-axis rotation (no gimbal-lock conversions). Extra targets
//! (reflectors 2..) are fixed links `target2, target3, ..` on the last frame. The tool
//! `Tx Ty Tz Rz(rz) Ry(ry) Rx(rx)` is the fixed joint `tool0_fixed` to `tool0` with
//! `xyz = (x, y, z)`, `rpy = (rx, ry, rz)`, which is URDF's own `Rz(yaw) Ry(pitch) Rx(roll)`.
//! URDF lengths are metres (kincal's mm / 1000); numbers are written at full precision.
//! kincal knows no axis limits: every joint gets the placeholder `[-2 pi, 2 pi]`, effort and
//! velocity 0, to be replaced by the manufacturer's values.

use crate::calib::kinematics::Geometry;
use std::fmt::Write;

/// The URDF text of `geo`, with robot name `name`.
pub fn to_urdf(name: &str, geo: &Geometry) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "<?xml version=\"1.0\"?>");
    let _ = writeln!(s, "<robot name=\"{}\">", xml_escape(name));
    let _ = writeln!(
        s,
        "  <!-- kincal: links base_link, frame_1..frame_{n} are the DH frames; metres, radians -->",
        n = geo.joints
    );
    if geo.has_joint_errors() {
        let why = super::GEOMETRY_ONLY.replace("this table", "this URDF");
        let _ = writeln!(
            s,
            "  <!-- kincal: {} -->",
            xml_escape(&why).replace("--", "- -")
        );
    }
    let _ = writeln!(s, "  <link name=\"base_link\"/>");
    for i in 1..=geo.joints {
        let _ = writeln!(s, "  <link name=\"link_{i}\"/>");
        let _ = writeln!(s, "  <link name=\"frame_{i}\"/>");
    }
    let _ = writeln!(s, "  <link name=\"tool0\"/>");
    for i in 0..geo.joints {
        let r = geo.row(i);
        let parent = if i == 0 {
            "base_link".to_string()
        } else {
            format!("frame_{i}")
        };
        let k = i + 1;
        joint(
            &mut s,
            &format!("joint_{k}"),
            &parent,
            &format!("link_{k}"),
            [0.0; 3],
            [0.0, 0.0, r.theta],
            true,
        );
        let xyz = [r.a / 1000.0, 0.0, r.d / 1000.0];
        joint(
            &mut s,
            &format!("frame_{k}_fixed"),
            &format!("link_{k}"),
            &format!("frame_{k}"),
            xyz,
            [r.alpha, 0.0, 0.0],
            false,
        );
    }
    let t = geo.tool();
    let xyz = [t.x / 1000.0, t.y / 1000.0, t.z / 1000.0];
    let flange = format!("frame_{}", geo.joints);
    joint(
        &mut s,
        "tool0_fixed",
        &flange,
        "tool0",
        xyz,
        [t.rx, t.ry, t.rz],
        false,
    );
    // Extra targets (reflectors 2..): fixed points on the flange, `target{k}`.
    for k in 1..geo.targets() {
        let o = geo.target_offset(k);
        let _ = writeln!(s, "  <link name=\"target{}\"/>", k + 1);
        joint(
            &mut s,
            &format!("target{}_fixed", k + 1),
            &flange,
            &format!("target{}", k + 1),
            [o.x / 1000.0, o.y / 1000.0, o.z / 1000.0],
            [0.0; 3],
            false,
        );
    }
    s.push_str("</robot>\n");
    s
}

fn joint(
    s: &mut String,
    name: &str,
    parent: &str,
    child: &str,
    xyz: [f64; 3],
    rpy: [f64; 3],
    revolute: bool,
) {
    let kind = if revolute { "revolute" } else { "fixed" };
    let _ = writeln!(s, "  <joint name=\"{name}\" type=\"{kind}\">");
    let _ = writeln!(s, "    <parent link=\"{parent}\"/>");
    let _ = writeln!(s, "    <child link=\"{child}\"/>");
    let _ = writeln!(
        s,
        "    <origin xyz=\"{} {} {}\" rpy=\"{} {} {}\"/>",
        xyz[0], xyz[1], xyz[2], rpy[0], rpy[1], rpy[2]
    );
    if revolute {
        let lim = std::f64::consts::TAU;
        let _ = writeln!(s, "    <axis xyz=\"0 0 1\"/>");
        let _ = writeln!(
            s,
            "    <limit lower=\"{}\" upper=\"{lim}\" effort=\"0\" velocity=\"0\"/>",
            -lim
        );
    }
    let _ = writeln!(s, "  </joint>");
}

fn xml_escape(v: &str) -> String {
    v.chars()
        .map(|c| match c {
            '&' => "&amp;".to_string(),
            '<' => "&lt;".to_string(),
            '>' => "&gt;".to_string(),
            '"' => "&quot;".to_string(),
            '\'' => "&apos;".to_string(),
            c => c.to_string(),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::kinematics::{rot_x, rot_y, rot_z, tool_pose};
    use crate::calib::robots::find_preset;
    use nalgebra::{Matrix3, Rotation3, Unit, Vector3};
    use rand::{Rng, SeedableRng};
    use std::collections::HashMap;

    type Pose = (Matrix3<f64>, Vector3<f64>);

    /// Forward kinematics of a parsed URDF from `base_link` to `tip`, in metres.
    fn urdf_fk(robot: &urdf_rs::Robot, tip: &str, q: &HashMap<String, f64>) -> Pose {
        let by_child: HashMap<&str, &urdf_rs::Joint> = robot
            .joints
            .iter()
            .map(|j| (j.child.link.as_str(), j))
            .collect();
        let mut chain = Vec::new();
        let mut link = tip;
        while link != "base_link" {
            let j = by_child[link];
            chain.push(j);
            link = j.parent.link.as_str();
        }
        let mut pose: Pose = (Matrix3::identity(), Vector3::zeros());
        for j in chain.iter().rev() {
            let (o, r) = (j.origin.xyz.0, j.origin.rpy.0);
            let mut rot = rot_z(r[2]) * rot_y(r[1]) * rot_x(r[0]);
            if j.joint_type == urdf_rs::JointType::Revolute {
                let axis = Unit::new_normalize(Vector3::from(j.axis.xyz.0));
                rot *= Rotation3::from_axis_angle(&axis, q[&j.name]).into_inner();
            }
            pose = (pose.0 * rot, pose.1 + pose.0 * Vector3::from(o));
        }
        pose
    }

    fn perturbed(name: &str, seed: u64) -> Geometry {
        let mut geo = find_preset(name).unwrap().geometry();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let n = geo.joints;
        for (idx, v) in geo.values.iter_mut().enumerate() {
            if !crate::calib::kinematics::ParamKind::from_index(idx, n).is_nongeometric() {
                *v += rng.gen_range(-0.02..0.02);
            }
        }
        geo
    }

    #[test]
    fn a_model_with_joint_errors_says_its_urdf_is_the_geometry_only() {
        let mut geo = perturbed("HP20D", 5);
        assert!(!to_urdf("x", &geo).contains("geometry only"));
        geo.values[crate::calib::kinematics::ParamKind::Compliance(1).index(6)] = 1e-5;
        let text = to_urdf("x", &geo);
        assert!(text.contains("geometry only") && text.contains("kincal correct"));
        urdf_rs::read_from_string(&text).unwrap();
    }

    #[test]
    fn the_urdf_parses_and_its_forward_kinematics_equals_kincals() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for (name, seed) in [("HP20D", 1), ("MH5-Hi", 2), ("MH6", 3)] {
            let geo = perturbed(name, seed);
            let robot =
                urdf_rs::read_from_string(&to_urdf(&format!("{name} <cal>"), &geo)).unwrap();
            assert_eq!(robot.name, format!("{name} <cal>"));
            for _ in 0..20 {
                let q: Vec<f64> = (0..geo.joints).map(|_| rng.gen_range(-3.0..3.0)).collect();
                let names = (0..geo.joints)
                    .map(|i| (format!("joint_{}", i + 1), q[i]))
                    .collect();
                let (r_u, p_u) = urdf_fk(&robot, "tool0", &names);
                let (r_k, p_k) = tool_pose(&geo, &q);
                let dp = (p_u * 1000.0 - p_k).norm();
                assert!(dp < 1e-9, "{name}: position differs by {dp} mm");
                assert!(
                    (r_u - r_k).abs().max() < 1e-12,
                    "{name}: orientation differs"
                );
            }
        }
    }

    #[test]
    fn extra_targets_are_fixed_links_at_their_points() {
        let mut robot = find_preset("HP20D").unwrap();
        robot.targets = vec![[60.0, -40.0, 150.0], [10.0, 90.0, 30.0]];
        let geo = robot.geometry();
        let urdf = urdf_rs::read_from_string(&to_urdf("three", &geo)).unwrap();
        let q = [0.3, -0.2, 0.5, 1.0, -0.7, 0.4];
        let names = (0..6).map(|i| (format!("joint_{}", i + 1), q[i])).collect();
        let mut f = crate::calib::kinematics::Frames::with_joints(6);
        for k in 1..3 {
            let (_, p_u) = urdf_fk(&urdf, &format!("target{}", k + 1), &names);
            crate::calib::kinematics::frames_into_target(&geo, &q, k, &mut f);
            let dp = (p_u * 1000.0 - f.point).norm();
            assert!(dp < 1e-9, "target {}: {dp} mm", k + 1);
        }
    }

    #[test]
    fn the_urdf_frames_are_the_dh_frames() {
        let geo = perturbed("MH5-Hi", 4);
        let robot = urdf_rs::read_from_string(&to_urdf("MH5-Hi", &geo)).unwrap();
        let q = [0.3, -0.2, 0.5, 1.0, -0.7, 0.4];
        let names = (0..6).map(|i| (format!("joint_{}", i + 1), q[i])).collect();
        let mut frames = crate::calib::kinematics::Frames::with_joints(6);
        crate::calib::kinematics::frames_into(&geo, &q, &mut frames);
        for i in 1..=6 {
            let (r, p) = urdf_fk(&robot, &format!("frame_{i}"), &names);
            assert!((p * 1000.0 - frames.origins[i]).norm() < 1e-9);
            assert!((r - frames.rots[i]).abs().max() < 1e-12);
        }
    }
}
