//! Peak memory of a job (issue 13): Stage 1 on 2,000 points with the 28 parameters of the
//! HP20D's DH model with the tool stays within 1.5x of Stage 2's peak on the same data (its
//! identifiable parameters), on the heavy objective (pair distances, a 16 MB distance cache).
//! Each case runs in a child process of this test binary (`KINCAL_PEAK_CASE`), which reports
//! its VmHWM from /proc/self/status; memory, not time, is asserted.

use kincal::calib::objective::{Measurements, Objective, Problem};
use kincal::calib::params::{
    BoundSettings, Method, ModelKind, Selection, build_model, invisible_reason,
};
use kincal::calib::robots::find_preset;
use kincal::calib::solve::anneal::SaSettings;
use kincal::calib::solve::{Control, Settings, SolverKind};
use kincal::calib::stage1::{AssessSpec, assess};
use kincal::calib::stage2::{Stage2Input, calibrate, identifiability};
use kincal::calib::synth::{SimSpec, simulate};

const CASE: &str = "KINCAL_PEAK_CASE";

fn vm_hwm_kb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .expect("VmHWM in /proc/self/status")
}

fn run_case(case: &str) {
    let robot = find_preset("HP20D").unwrap();
    let mut spec = SimSpec::new(Method::ThreeD, 2000, 0.02, 1);
    spec.validation_points = 0;
    let s = simulate(&robot, &spec).unwrap();
    let meas = Measurements::three_d(6, s.calibration.q, s.calibration.values);
    let dh = build_model(&robot, ModelKind::Dh, true).selection;
    assert_eq!(dh.len(), 28);
    let before = vm_hwm_kb();
    match case {
        "stage2" => {
            let visible: Vec<_> = dh
                .kinds
                .iter()
                .copied()
                .filter(|k| invisible_reason(*k).is_none())
                .collect();
            let full = Selection::new(visible, 6);
            let sub = meas.subset(&(0..200).collect::<Vec<_>>());
            let mut p = Problem::new(robot.geometry(), full.indices.clone(), sub);
            let id = identifiability(&mut p, &vec![0.0; full.len()], &full.kinds);
            let mut keep = id.recommended.clone();
            keep.sort_unstable();
            let sel = Selection::new(keep.iter().map(|&k| full.kinds[k]).collect(), 6);
            let bounds = BoundSettings::default();
            let input = Stage2Input {
                robot: &robot,
                meas: &meas,
                selection: &sel,
                bounds: &bounds,
                solver: SolverKind::TrustRegion,
                settings: Settings::default().with_max_iterations(3),
                objective: Objective::Distances,
                relax_points_rule: true,
            };
            calibrate(&input, Control::default()).unwrap();
        }
        "stage1" => {
            let spec = AssessSpec {
                starts: 4,
                objective: Objective::Distances,
                tr_iterations: 2,
                sa: SaSettings::new(3, 0.5, 40).unwrap(),
                ..AssessSpec::default()
            };
            let bounds = BoundSettings::default();
            assess(&robot, &meas, &dh, &bounds, &spec, Control::default()).unwrap();
        }
        other => panic!("unknown case {other}"),
    }
    println!("PEAK {before} {}", vm_hwm_kb());
}

/// Runs `case` in a child process; returns (VmHWM before the job, after), MB.
fn measure(case: &str) -> (f64, f64) {
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "peak_memory_child",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env(CASE, case)
        .env("RAYON_NUM_THREADS", "2")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The libtest harness prints its own status on the same line.
    let line = text
        .split("PEAK ")
        .nth(1)
        .and_then(|t| t.lines().next())
        .unwrap_or_else(|| panic!("no PEAK line in {text}"));
    let v: Vec<f64> = line
        .split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect();
    (v[0] / 1024.0, v[1] / 1024.0)
}

/// The child side: does nothing unless started by `stage_1_peak_memory_is_within_1_5x_of_stage_2`.
#[test]
fn peak_memory_child() {
    if let Ok(case) = std::env::var(CASE) {
        run_case(&case);
    }
}

#[test]
fn stage_1_peak_memory_is_within_1_5x_of_stage_2() {
    let (b2, p2) = measure("stage2");
    let (b1, p1) = measure("stage1");
    eprintln!("Stage 2: {b2:.1} -> {p2:.1} MB; Stage 1: {b1:.1} -> {p1:.1} MB");
    // The distance cache alone is 16 MB: Stage 2 must have held it.
    assert!(p2 - b2 > 15.0, "Stage 2 grew only {:.1} MB", p2 - b2);
    assert!(
        p1 <= 1.5 * p2,
        "Stage 1 peak {p1:.1} MB > 1.5 x Stage 2's {p2:.1} MB"
    );
    assert!(
        p1 - b1 <= 1.5 * (p2 - b2),
        "Stage 1 grew {:.1} MB > 1.5 x Stage 2's {:.1} MB",
        p1 - b1,
        p2 - b2
    );
}
