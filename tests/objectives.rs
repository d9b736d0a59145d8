//! The positions objective against eq. 3.9's distances on simulated data: the same calibration
//! (held-out error within 5%, estimates within their standard errors), the device frame found.

mod common;

use common::{dh_minus, measurements, robot, sim, true_deltas};
use kincal::calib::kinematics::tool_point;
use kincal::calib::objective::{Objective, rotation_angles};
use kincal::calib::params::{BoundSettings, Method};
use kincal::calib::rigid::fit_rigid;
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

/// A simulated HP20D file (Table 4.1's errors as the truth) as kincal reads uploads.
fn hp20d_dataset(points: usize, seed: u64) -> kincal::dataset::Dataset {
    let r = robot("HP20D");
    let s = sim(&r, Method::ThreeD, points, 0.02, seed);
    let mut csv = String::from("q1,q2,q3,q4,q5,q6,x,y,z\n");
    for (q, v) in s
        .calibration
        .q
        .chunks(6)
        .zip(s.calibration.values.chunks(3))
    {
        let deg: Vec<String> = q.iter().map(|a| format!("{}", a.to_degrees())).collect();
        csv += &format!("{},{},{},{}\n", deg.join(","), v[0], v[1], v[2]);
    }
    kincal::dataset::parse_csv(csv.as_bytes(), usize::MAX).unwrap()
}

#[test]
fn auto_widens_a_bound_that_holds_a_parameter_and_says_so() {
    // The truth moves a2 by 0.971 mm; a bound of +-0.4 mm pins it. Auto doubles that bound while
    // cross-validation improves, and reports it; the estimate then ends inside the box.
    let data = hp20d_dataset(87, 1);
    let spec: kincal::job::spec::JobSpec = serde_json::from_value(serde_json::json!({
        "model": "auto", "bound_overrides": {"a2": 0.4}
    }))
    .unwrap();
    let job = kincal::job::prepare::prepare(&spec, robot("HP20D"), &data).unwrap();
    let doc = serde_json::to_value(
        kincal::job::execute::execute(&job, kincal::calib::solve::Control::default()).unwrap(),
    )
    .unwrap();
    let widened = doc["auto"]["widened_bounds"].as_array().unwrap();
    let a2 = widened
        .iter()
        .find(|w| w["name"] == "a2")
        .unwrap_or_else(|| panic!("a2 not widened: {}", doc["auto"]));
    assert_eq!(a2["from"], 0.4);
    assert!(a2["to"].as_f64().unwrap() >= 1.6 - 1e-12, "{a2}");
    let est = doc["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "a2")
        .expect("a2 estimated");
    assert_eq!(est["at_bound"], false, "{est}");
    assert!(
        (est["delta"].as_f64().unwrap() - 0.971).abs() < 0.05,
        "{est}"
    );
    // Without the tight bound nothing needs widening.
    let spec: kincal::job::spec::JobSpec =
        serde_json::from_value(serde_json::json!({"model": "auto"})).unwrap();
    let job = kincal::job::prepare::prepare(&spec, robot("HP20D"), &data).unwrap();
    let doc = serde_json::to_value(
        kincal::job::execute::execute(&job, kincal::calib::solve::Control::default()).unwrap(),
    )
    .unwrap();
    assert!(
        doc["auto"]["widened_bounds"].as_array().unwrap().is_empty(),
        "{}",
        doc["auto"]
    );
}

#[test]
fn a_cancelled_auto_job_stops_as_cancelled_and_reports_progress_on_the_way() {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicBool, Ordering};
    let data = hp20d_dataset(40, 2);
    let spec: kincal::job::spec::JobSpec =
        serde_json::from_value(serde_json::json!({"model": "auto"})).unwrap();
    let job = kincal::job::prepare::prepare(&spec, robot("HP20D"), &data).unwrap();
    // Cancel as soon as the choice reports its first progress past zero.
    let cancel = AtomicBool::new(false);
    let seen = Mutex::new(Vec::new());
    let on = |p: f64| {
        seen.lock().unwrap().push(p);
        if p > 0.0 {
            cancel.store(true, Ordering::Relaxed);
        }
    };
    let out = kincal::job::execute::execute(
        &job,
        kincal::calib::solve::Control::new(Some(&cancel), None).with_progress(&on),
    );
    assert_eq!(
        out.unwrap_err(),
        kincal::job::RunError::Calib(kincal::calib::Error::Stopped(
            kincal::calib::Stop::Cancelled
        ))
    );
    let seen = seen.into_inner().unwrap();
    assert!(
        seen.len() >= 2 && seen.iter().all(|p| (0.0..0.9).contains(p)),
        "{seen:?}"
    );
    // Uncancelled, the same job runs to its end with progress rising to 1.
    let last = Mutex::new(0.0);
    let on = |p: f64| *last.lock().unwrap() = p;
    kincal::job::execute::execute(
        &job,
        kincal::calib::solve::Control::default().with_progress(&on),
    )
    .unwrap();
    assert_eq!(*last.lock().unwrap(), 1.0);
}

#[test]
fn a_cancel_during_one_long_pass_is_seen_within_200_ms() {
    use kincal::calib::objective::Problem;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::{Duration, Instant};
    // 5,000 points: 12.5 million pair distances, a pass of about a second or more here.
    let r = robot("HP20D");
    let s = sim(&r, Method::ThreeD, 5000, 0.0, 21);
    let m = measurements(&r, &s, Method::ThreeD);
    let sel = dh_minus(&r);
    let problem = Problem::new(r.geometry(), sel.indices.clone(), m);
    let dim = problem.dim();
    let x = vec![0.0; dim];
    let cancel = AtomicBool::new(false);
    let (mut jtj, mut jtr) = (vec![0.0; dim * dim], vec![0.0; dim]);
    let (cost, seen_after) = std::thread::scope(|sc| {
        let cancelled_at = sc.spawn(|| {
            std::thread::sleep(Duration::from_millis(150));
            cancel.store(true, Ordering::Relaxed);
            Instant::now()
        });
        let (cost, returned) = Control::new(Some(&cancel), None).watch(|c| {
            let mut p = problem.clone().with_interrupt(c.interrupt());
            let cost = p.normal(&x, &mut jtj, &mut jtr);
            (cost, Instant::now())
        });
        (
            cost,
            returned.saturating_duration_since(cancelled_at.join().unwrap()),
        )
    });
    // The pass was cut (its result is not finite), not finished, and soon after the cancel.
    assert!(cost.is_nan(), "the pass ran to its end: cost {cost}");
    println!(
        "cancel seen {:.1} ms after it was set, inside a 12.5 M-pair pass",
        seen_after.as_secs_f64() * 1e3
    );
    assert!(
        seen_after < Duration::from_millis(200),
        "seen after {seen_after:?}"
    );
}
