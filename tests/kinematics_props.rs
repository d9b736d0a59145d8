//! Kinematics: analytic Jacobians against finite differences on random robots, configurations
//! and parameter sets (proptest), and the presets' poses against hand computation.

use kincal::calib::kinematics::{
    DhRow, Frames, Geometry, Tool, frames_into, point_jacobian, tool_point,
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
        let sel = prop::collection::vec(any::<bool>(), 4 * n + 6);
        (rows, tool, q, sel).prop_map(|(rows, t, q, sel)| {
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
            (Geometry::new(&rows, &tool), q, idx)
        })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Central differences with h = 1e-6 agree with the analytic columns to 1e-5 mm per unit.
    #[test]
    fn analytic_point_jacobian_equals_finite_differences((geo, q, sel) in robot_strategy()) {
        let n = geo.joints;
        let mut frames = Frames::with_joints(n);
        frames_into(&geo, &q, &mut frames);
        let m = sel.len();
        let mut jac = vec![0.0; 3 * m];
        point_jacobian(&frames, n, &sel, &mut jac);
        for (c, &idx) in sel.iter().enumerate() {
            let h = 1e-6;
            let mut gp = geo.clone();
            gp.values[idx] += h;
            let mut gm = geo.clone();
            gm.values[idx] -= h;
            let fd = (tool_point(&gp, &q) - tool_point(&gm, &q)) / (2.0 * h);
            for r in 0..3 {
                let a = jac[r * m + c];
                prop_assert!((a - fd[r]).abs() < 1e-5 * (1.0 + a.abs()), "param {idx} row {r}: {a} vs {}", fd[r]);
            }
        }
    }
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
