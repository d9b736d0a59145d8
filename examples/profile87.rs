//! Where Stage 2's time goes on the HP20D DH(-) case (87 points): per-piece averages.
use kincal::calib::objective::{Measurements, Problem};
use kincal::calib::params::{BoundSettings, Method, ModelKind, build_model};
use kincal::calib::robots::find_preset;
use kincal::calib::solve::{Control, Settings, SolverKind};
use kincal::calib::stage2::{Stage2Input, calibrate, identifiability};
use kincal::calib::synth::{SimSpec, simulate};
use std::time::Instant;

/// Fastest of `n` runs, in microseconds (the machine is shared; the minimum is the signal).
fn avg<F: FnMut()>(n: usize, mut f: F) -> f64 {
    (0..n)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64() * 1e6
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let robot = find_preset("HP20D").unwrap();
    let sel = build_model(&robot, ModelKind::DhMinus, true).selection;
    let s = simulate(&robot, &SimSpec::new(Method::ThreeD, 87, 0.02, 1)).unwrap();
    let meas = Measurements::three_d(6, s.calibration.q, s.calibration.values);
    let bounds = BoundSettings::default();
    let input = Stage2Input {
        robot: &robot,
        meas: &meas,
        selection: &sel,
        bounds: &bounds,
        solver: SolverKind::TrustRegion,
        settings: Settings::default(),
        objective: kincal::calib::objective::Objective::Distances,
        relax_points_rule: false,
    };
    let mut p = Problem::new(robot.geometry(), sel.indices.clone(), meas.clone());
    let x = vec![0.0; 11];
    let (mut h, mut g) = (vec![0.0; 121], vec![0.0; 11]);
    println!(
        "calibrate   {:.1} us",
        avg(300, || {
            calibrate(&input, Control::default()).unwrap();
        })
    );
    let mut k = 0.0;
    println!(
        "normal      {:.1} us",
        avg(1000, || {
            k += 1e-9;
            p.normal(&[k; 11], &mut h, &mut g);
        })
    );
    println!(
        "cost        {:.1} us",
        avg(1000, || {
            p.cost(&x);
        })
    );
    println!(
        "summary     {:.1} us",
        avg(1000, || {
            p.summary(&x);
        })
    );
    println!(
        "jtb_gram    {:.1} us",
        avg(300, || {
            p.jtb_gram(&x);
        })
    );
    println!(
        "identify    {:.1} us",
        avg(300, || {
            identifiability(&mut p, &x, &sel.kinds);
        })
    );
    println!(
        "new problem {:.1} us",
        avg(300, || {
            Problem::new(robot.geometry(), sel.indices.clone(), meas.clone());
        })
    );
}
