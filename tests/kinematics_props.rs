//! Kinematics: analytic Jacobians against finite differences on random robots, configurations
//! and parameter sets (proptest), and the presets' poses against hand computation.

use kincal::calib::kinematics::{
    DhRow, Frames, Geometry, MassModel, ParamKind, Tool, frames_with, point_jacobian, tool_point,
};
use kincal::calib::robots::find_preset;
use nalgebra::Vector3;
use proptest::prelude::*;

fn robot_strategy() -> impl Strategy<Value = (Geometry, Vec<f64>, Vec<usize>)> {
    (1usize..=7).prop_flat_map(|n| {
        let rows = prop::collection::vec(
            (
                -500.0..500.0f64,
                -800.0..800.0f64,
                -3.2..3.2f64,
                -3.2..3.2f64,
            ),
            n,
        );
        let tool = prop::array::uniform6(-150.0..150.0f64);
        let q = prop::collection::vec(-3.2..3.2f64, n);
        let len = Geometry::new(
            &vec![
                DhRow {
                    d: 0.0,
                    a: 0.0,
                    alpha: 0.0,
                    theta: 0.0
                };
                n
            ],
            &Tool::default(),
        )
        .len();
        let sel = prop::collection::vec(any::<bool>(), len);
        // Pose-dependent joint errors (small, as real ones are) and the masses behind them.
        let errors = prop::collection::vec(-1e-3..1e-3f64, len - 4 * n - 6);
        let masses =
            prop::collection::vec((0.0..20.0f64, prop::array::uniform3(-200.0..200.0f64)), n);
        let gravity = prop::array::uniform3(-1.0..1.0f64);
        (rows, tool, q, sel, errors, masses, gravity).prop_map(
            |(rows, t, q, sel, errors, masses, gravity)| {
                let rows: Vec<DhRow> = rows
                    .into_iter()
                    .map(|(d, a, alpha, theta)| DhRow { d, a, alpha, theta })
                    .collect();
                let tool = Tool {
                    x: t[0],
                    y: t[1],
                    z: t[2],
                    rx: t[3] / 50.0,
                    ry: t[4] / 50.0,
                    rz: t[5] / 50.0,
                };
                let idx: Vec<usize> = sel
                    .iter()
                    .enumerate()
                    .filter(|(_, b)| **b)
                    .map(|(i, _)| i)
                    .collect();
                let mut geo = Geometry::new(&rows, &tool).with_masses(MassModel {
                    links: Some(
                        masses
                            .into_iter()
                            .map(|(m, c)| (m, Vector3::from(c)))
                            .collect(),
                    ),
                    payload: Some((2.0, Vector3::new(10.0, -20.0, 30.0))),
                    gravity: Vector3::from(gravity)
                        .try_normalize(1e-6)
                        .unwrap_or(Vector3::z()),
                });
                let n4 = 4 * rows.len() + 6;
                for (k, e) in errors.iter().enumerate() {
                    // Compliances in rad per N m: 1e-3 rad at about 100 N m.
                    let kind = ParamKind::from_index(n4 + k, rows.len());
                    let scale = if matches!(kind, ParamKind::Compliance(_)) {
                        1e-2
                    } else {
                        1.0
                    };
                    geo.values[n4 + k] = e * scale;
                }
                (geo, q, idx)
            },
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Central differences with h = 1e-6 agree with the analytic columns to 1e-5 mm per unit,
    /// the compliance and harmonic columns too, with the gravity torques held as a problem
    /// holds them (taken once per pose).
    #[test]
    fn analytic_point_jacobian_equals_finite_differences((geo, q, sel) in robot_strategy()) {
        let n = geo.joints;
        let mut tau = vec![0.0; n];
        geo.torques(&q, &mut tau);
        let mut frames = Frames::with_joints(n);
        frames_with(&geo, &q, Some(&tau), 0, &mut frames);
        let m = sel.len();
        let mut jac = vec![0.0; 3 * m];
        point_jacobian(&frames, n, &sel, &mut jac);
        let point = |g: &Geometry| {
            let mut f = Frames::with_joints(n);
            frames_with(g, &q, Some(&tau), 0, &mut f);
            f.point
        };
        for (c, &idx) in sel.iter().enumerate() {
            let h = 1e-6;
            let mut gp = geo.clone();
            gp.values[idx] += h;
            let mut gm = geo.clone();
            gm.values[idx] -= h;
            let fd = (point(&gp) - point(&gm)) / (2.0 * h);
            for r in 0..3 {
                let a = jac[r * m + c];
                prop_assert!((a - fd[r]).abs() < 1e-5 * (1.0 + a.abs()), "param {idx} row {r}: {a} vs {}", fd[r]);
            }
        }
    }
}

/// The joint errors move the point exactly as the same change of the joint readings does.
#[test]
fn joint_errors_act_as_joint_angle_changes() {
    let mut geo = find_preset("HP20D").unwrap().geometry();
    let q = [0.3, -0.4, 0.2, 1.1, -0.6, 0.9];
    let (c2, h3s1, h5c2) = (2e-5, 1e-3, -4e-4);
    let mut tau = [0.0; 6];
    geo.torques(&q, &mut tau);
    assert!(tau[0].abs() < 1e-9 && tau[1].abs() > 1.0, "{tau:?}");
    geo.values[ParamKind::Compliance(1).index(6)] = c2;
    geo.values[ParamKind::parse("h3_s1", 6).unwrap().index(6)] = h3s1;
    geo.values[ParamKind::parse("h5_c2", 6).unwrap().index(6)] = h5c2;
    let mut moved = q;
    moved[1] += c2 * tau[1];
    moved[2] += h3s1 * q[2].sin();
    moved[4] += h5c2 * (2.0 * q[4]).cos();
    let rigid = find_preset("HP20D").unwrap().geometry();
    let (want, got) = (tool_point(&rigid, &moved), tool_point(&geo, &q));
    assert!((want - got).norm() < 1e-9, "{want} vs {got}");
    assert!((tool_point(&rigid, &q) - got).norm() > 0.1);
}

fn q0() -> Vec<f64> {
    vec![0.0; 6]
}

#[test]
fn presets_at_zero_equal_the_hand_computed_tool_points() {
    // HP20D: o6 = (a1 + d4, 0, a2 + a3 - d6), wrist pointing down; tool (x, -y, -z) in base axes.
    let cases = [
        (
            "HP20D",
            Vector3::new(
                150.0 + 795.0 + 2.549,
                -0.342,
                760.0 + 140.0 - 105.0 - 70.079,
            ),
        ),
        (
            "MH6",
            Vector3::new(
                150.0 + 640.0 + 0.951,
                149.920,
                614.0 + 155.0 - 95.0 - 138.040,
            ),
        ),
        // MH5-Hi has no -90 offset on joint 5: the flange points along +x.
        (
            "MH5-Hi",
            Vector3::new(88.0 + 305.0 + 80.0 - 17.78, -100.0, 310.0 + 40.0),
        ),
    ];
    for (name, want) in cases {
        let geo = find_preset(name).unwrap().geometry();
        let got = tool_point(&geo, &q0());
        assert!((got - want).norm() < 1e-9, "{name}: {got} vs {want}");
    }
}

#[test]
fn joint_one_rotates_the_tool_point_about_the_base_axis() {
    let geo = find_preset("HP20D").unwrap().geometry();
    let mut q = q0();
    q[0] = 90f64.to_radians();
    let p = tool_point(&geo, &q);
    let want = Vector3::new(0.342, 150.0 + 795.0 + 2.549, 795.0 - 70.079);
    assert!((p - want).norm() < 1e-9, "{p} vs {want}");
}
