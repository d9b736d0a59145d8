//! Peak memory of a job, and the cost model's rate.
//!
//! `cargo run --release --example peak_mem` runs each case in a child process of its own (this
//! binary again, with `--case NAME`) and prints the child's high-water mark (VmHWM from
//! /proc/self/status) after the job, minus its mark just before the job (data generated, nothing
//! solved): Stage 1 and Stage 2 on 2,000 simulated HP20D points with 28 parameters (the full DH
//! model with the tool), on the distances objective (the heavy one: a 2 M-pair distance cache)
//! and on positions, and the ratio Stage 1 / Stage 2.
//! `--rate` times a few jobs against their cost estimates (`calib::cost`), to calibrate
//! `OPS_PER_CORE_SECOND`.

use kincal::calib::cost::{self, CostSpec, CostStage};
use kincal::calib::objective::{Measurements, Objective, Problem};
use kincal::calib::params::{
    BoundSettings, Method, ModelKind, Selection, build_model, invisible_reason,
};
use kincal::calib::robots::find_preset;
use kincal::calib::solve::{Control, Settings, SolverKind};
use kincal::calib::stage1::{AssessSpec, assess};
use kincal::calib::stage2::{Stage2Input, calibrate, identifiability};
use kincal::calib::synth::{SimSpec, simulate};
use std::process::Command;
use std::time::Instant;

const POINTS: usize = 2000;

fn vm_hwm_kb() -> f64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
        })
        .unwrap_or(f64::NAN)
}

/// The data, the full DH model with the tool (28 parameters of the HP20D: what Stage 1 takes),
/// and its identifiable part (what Stage 2 accepts): less what distances cannot see, reduced
/// to full rank by the Jacobian analysis (as model auto's `identifiable` candidate is).
fn setup(points: usize) -> (Measurements, Selection, Selection) {
    let robot = find_preset("HP20D").unwrap();
    let mut spec = SimSpec::new(Method::ThreeD, points, 0.02, 1);
    spec.validation_points = 0;
    let s = simulate(&robot, &spec).unwrap();
    let meas = Measurements::three_d(6, s.calibration.q, s.calibration.values);
    let dh = build_model(&robot, ModelKind::Dh, true).selection;
    let full: Vec<_> = dh
        .kinds
        .clone()
        .into_iter()
        .filter(|k| invisible_reason(*k).is_none())
        .collect();
    let full = Selection::new(full, 6);
    let mut p = Problem::new(
        robot.geometry(),
        full.indices.clone(),
        meas.subset(&(0..200).collect::<Vec<_>>()),
    );
    let id = identifiability(&mut p, &vec![0.0; full.len()], &full.kinds);
    let mut keep = id.recommended.clone();
    keep.sort_unstable();
    let sel = Selection::new(keep.iter().map(|&k| full.kinds[k]).collect(), 6);
    (meas, dh, sel)
}

fn stage2(meas: &Measurements, sel: &Selection, objective: Objective, iterations: usize) {
    let robot = find_preset("HP20D").unwrap();
    let bounds = BoundSettings::default();
    let input = Stage2Input {
        robot: &robot,
        meas,
        selection: sel,
        bounds: &bounds,
        solver: SolverKind::TrustRegion,
        settings: Settings::default().with_max_iterations(iterations),
        objective,
        relax_points_rule: true,
    };
    let r = calibrate(&input, Control::default()).unwrap();
    std::hint::black_box(r.rms_after);
}

fn stage1(meas: &Measurements, sel: &Selection, objective: Objective, starts: usize) {
    let robot = find_preset("HP20D").unwrap();
    let spec = AssessSpec {
        starts,
        objective,
        tr_iterations: 5,
        sa: kincal::calib::solve::anneal::SaSettings::new(10, 0.5, 40).unwrap(),
        ..AssessSpec::default()
    };
    let r = assess(
        &robot,
        meas,
        sel,
        &BoundSettings::default(),
        &spec,
        Control::default(),
    )
    .unwrap();
    std::hint::black_box(r.solutions.len());
}

/// Runs one case in this process and prints `before_kb after_kb`.
fn case(name: &str) {
    let (meas, dh, sel) = setup(POINTS);
    let objective = if name.ends_with("positions") {
        Objective::Positions
    } else {
        Objective::Distances
    };
    let before = vm_hwm_kb();
    match name.split('-').next().unwrap() {
        // A few iterations: the peak is reached in the first pass and the covariance.
        "stage2" => stage2(&meas, &sel, objective, 5),
        // Eight starts on all cores at once (each a clone of the base problem).
        "stage1" => stage1(&meas, &dh, objective, 8),
        other => panic!("unknown case {other}"),
    }
    println!("{before} {}", vm_hwm_kb());
}

fn rate() {
    println!("job,points,estimate_gop,seconds,gop_per_s");
    for (name, n) in [
        ("stage2-distances", 800),
        ("stage2-positions", 2000),
        ("stage1-positions", 800),
    ] {
        let (meas, dh, sel) = setup(n);
        let sel = if name.starts_with("stage1") { dh } else { sel };
        let objective = if name.ends_with("positions") {
            Objective::Positions
        } else {
            Objective::Distances
        };
        let t = Instant::now();
        let stage = if name.starts_with("stage1") {
            rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .unwrap()
                .install(|| {
                    let robot = find_preset("HP20D").unwrap();
                    let spec = AssessSpec {
                        starts: 4,
                        objective,
                        ..AssessSpec::default()
                    };
                    assess(
                        &robot,
                        &meas,
                        &sel,
                        &BoundSettings::default(),
                        &spec,
                        Control::default(),
                    )
                    .unwrap();
                });
            CostStage::Assess {
                starts: 4,
                objective,
                annealing: 150,
                tr_iterations: 100,
            }
        } else {
            rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .unwrap()
                .install(|| stage2(&meas, &sel, objective, 200));
            CostStage::Identify
        };
        let secs = t.elapsed().as_secs_f64();
        let est = cost::estimate(&CostSpec {
            method: Method::ThreeD,
            rows: n,
            poses: meas.distinct_poses(),
            pairs: meas.residual_count(),
            params: sel.len(),
            objective,
            stage,
            auto: None,
            drop_outliers: false,
            validation_rows: 0,
        });
        println!(
            "{name},{n},{:.2},{secs:.2},{:.2}",
            est.total_gop,
            est.total_gop / secs
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--case") {
        return case(&args[i + 1]);
    }
    if args.iter().any(|a| a == "--rate") {
        return rate();
    }
    let exe = std::env::current_exe().unwrap();
    let run = |name: &str| -> (f64, f64) {
        let out = Command::new(&exe).args(["--case", name]).output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let s = String::from_utf8(out.stdout).unwrap();
        let v: Vec<f64> = s.split_whitespace().map(|t| t.parse().unwrap()).collect();
        (v[0] / 1024.0, v[1] / 1024.0)
    };
    let (_, dh, sel) = setup(200);
    println!(
        "{POINTS} points; Stage 1: {} parameters (HP20D, DH with the tool), Stage 2: its {} identifiable ones; {} threads",
        dh.len(),
        sel.len(),
        rayon::current_num_threads()
    );
    println!("case,base_mb,peak_mb,job_mb");
    for objective in ["distances", "positions"] {
        let (b2, p2) = run(&format!("stage2-{objective}"));
        let (b1, p1) = run(&format!("stage1-{objective}"));
        println!("stage2-{objective},{b2:.1},{p2:.1},{:.1}", p2 - b2);
        println!("stage1-{objective},{b1:.1},{p1:.1},{:.1}", p1 - b1);
        println!(
            "ratio stage1/stage2 ({objective}): peak {:.2}, job {:.2}",
            p1 / p2,
            (p1 - b1) / (p2 - b2)
        );
    }
}
