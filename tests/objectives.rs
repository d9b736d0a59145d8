//! The positions objective against eq. 3.9's distances on simulated data: the same calibration
//! (held-out error within 5%, estimates within their standard errors), the device frame found.

mod common;

use common::{dh_minus, measurements, robot, sim, true_deltas};
use kincal::calib::kinematics::tool_point;
use kincal::calib::metrics::align::fit_rigid;
use kincal::calib::objective::{Objective, rotation_angles};
use kincal::calib::params::{BoundSettings, Method};
use kincal::calib::solve::{Control, Settings, SolverKind};
use kincal::calib::stage2::{Stage2Input, Stage2Result, calibrate};
use nalgebra::Vector3;

fn fit(
    r: &kincal::calib::robots::Robot,
    m: &kincal::calib::objective::Measurements,
    o: Objective,
) -> Stage2Result {
    let sel = dh_minus(r);
    let bounds = BoundSettings::default();
    calibrate(
        &Stage2Input {
            robot: r,
            meas: m,
            selection: &sel,
            bounds: &bounds,
            solver: SolverKind::TrustRegion,
            settings: Settings::default(),
            objective: o,
            relax_points_rule: false,
        },
        Control::default(),
    )
    .unwrap()
}

#[test]
fn positions_give_the_calibration_distances_give() {
    for name in ["HP20D", "MH5-Hi"] {
        let r = robot(name);
        let s = sim(&r, Method::ThreeD, 87, 0.02, 4);
        let m = measurements(&r, &s, Method::ThreeD);
        let d = fit(&r, &m, Objective::Distances);
        let p = fit(&r, &m, Objective::Positions);
        assert_eq!(p.objective, Objective::Positions);
        assert!(p.report.termination.converged() && d.report.termination.converged());
        let truth = true_deltas(&s, &dh_minus(&r));
        for ((ed, ep), t) in d.estimates.iter().zip(&p.estimates).zip(&truth) {
            let se = ed.std_error.max(ep.std_error);
            assert!(
                (ed.delta - ep.delta).abs() <= 3.0 * se,
                "{name} {}: distances {} positions {} (se {se})",
                ed.kind.name(),
                ed.delta,
                ep.delta
            );
            assert!(
                (ep.delta - t).abs() <= 5.0 * ep.std_error.max(1e-6),
                "{name} {}",
                ep.kind.name()
            );
        }
        // Held-out error after a rigid fit, for both.
        let q = &s.validation.q;
        let meas: Vec<Vector3<f64>> = s
            .validation
            .values
            .chunks(3)
            .map(|c| Vector3::new(c[0], c[1], c[2]))
            .collect();
        let held_out = |g: &kincal::calib::kinematics::Geometry| {
            let pts: Vec<Vector3<f64>> = q.chunks(6).map(|qi| tool_point(g, qi)).collect();
            let t = fit_rigid(&meas, &pts).unwrap();
            (pts.iter()
                .zip(&meas)
                .map(|(a, b)| (a - t.apply(b)).norm_squared())
                .sum::<f64>()
                / pts.len() as f64)
                .sqrt()
        };
        let (vd, vp) = (held_out(&d.calibrated), held_out(&p.calibrated));
        assert!(
            (vp - vd).abs() <= 0.05 * vd,
            "{name}: held-out distances {vd} positions {vp}"
        );
        // The frame found is the simulation's (m = R p + t, so base = R^T m - R^T t).
        let (rs, ts) = s.frame.unwrap();
        let (rb, tb) = (rs.transpose(), -(rs.transpose() * ts));
        let f = p.frame.unwrap().0;
        let a = rotation_angles(&rb);
        for k in 0..3 {
            assert!(
                (f[k] - tb[k]).abs() < 1.0,
                "{name} frame translation {k}: {} vs {}",
                f[k],
                tb[k]
            );
            assert!((f[3 + k] - a[k]).abs() < 1e-3, "{name} frame angle {k}");
        }
    }
}
