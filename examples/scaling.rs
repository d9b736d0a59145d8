//! Stage 2 time and peak memory as the number of 3DCAL points grows (HP20D DH(-)):
//! `cargo run --release --example scaling -- 50 500 1000 2000 5000`. Peak memory is the
//! process's high-water mark (VmHWM), so run one size per process for a clean figure.

use kincal::calib::objective::{Measurements, Objective};
use kincal::calib::params::{BoundSettings, Method, ModelKind, build_model};
use kincal::calib::robots::find_preset;
use kincal::calib::solve::{Control, Settings, SolverKind};
use kincal::calib::stage2::{Stage2Input, calibrate};
use kincal::calib::synth::{SimSpec, simulate};
use std::time::Instant;

fn peak_rss_mb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM"))
                .map(|l| l.to_string())
        })
        .and_then(|l| {
            l.split_whitespace()
                .nth(1)
                .and_then(|v| v.parse::<f64>().ok())
        })
        .map(|kb| kb / 1024.0)
        .unwrap_or(f64::NAN)
}

fn main() {
    let robot = find_preset("HP20D").unwrap();
    let sel = build_model(&robot, ModelKind::DhMinus, true).selection;
    let bounds = BoundSettings::default();
    let sizes: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    println!("points,distances,iterations,solve_s,peak_rss_mb,rms_after_mm");
    for n in if sizes.is_empty() {
        vec![50, 500, 1000, 2000, 5000]
    } else {
        sizes
    } {
        let mut spec = SimSpec::new(Method::ThreeD, n, 0.02, 1);
        spec.validation_points = 0;
        let s = simulate(&robot, &spec).unwrap();
        let meas = Measurements::three_d(6, s.calibration.q, s.calibration.values);
        let input = Stage2Input {
            robot: &robot,
            meas: &meas,
            selection: &sel,
            bounds: &bounds,
            solver: SolverKind::TrustRegion,
            settings: Settings::default(),
            objective: Objective::Distances,
            relax_points_rule: false,
        };
        let t = Instant::now();
        let res = calibrate(&input, Control::default()).unwrap();
        let secs = t.elapsed().as_secs_f64();
        println!(
            "{n},{},{},{secs:.3},{:.1},{:.4}",
            n * (n - 1) / 2,
            res.report.iterations,
            peak_rss_mb(),
            res.rms_after
        );
    }
}
