//! Criterion benchmarks of the core: Stage 2 on the dissertation's cases and Stage 1 on the
//! 14-parameter HP20D search of Table 3.6. `scripts/bench.sh` runs these beside scipy.

use criterion::{Criterion, criterion_group, criterion_main};
use kincal::calib::objective::{Measurements, Objective};
use kincal::calib::params::{BoundSettings, Method, ModelKind, build_model, parse_selection};
use kincal::calib::robots::{Robot, find_preset};
use kincal::calib::solve::{Control, Settings, SolverKind};
use kincal::calib::stage1::{AssessSpec, assess};
use kincal::calib::stage2::{Stage2Input, calibrate};
use kincal::calib::synth::{SimSpec, simulate};
use std::hint::black_box;

fn data(robot: &Robot, method: Method, points: usize) -> Measurements {
    let s = simulate(robot, &SimSpec::new(method, points, 0.02, 1)).unwrap();
    let q = s.calibration.q.clone();
    match method {
        Method::ThreeD => Measurements::three_d(6, q, s.calibration.values),
        Method::OneD => Measurements::one_d(6, q, s.calibration.values),
    }
}

fn stage2(c: &mut Criterion) {
    let bounds = BoundSettings::default();
    for (name, method, points, tool) in [
        ("HP20D", Method::ThreeD, 87, true),
        ("MH6", Method::OneD, 105, false),
    ] {
        let robot = find_preset(name).unwrap();
        let meas = data(&robot, method, points);
        let sel = build_model(&robot, ModelKind::DhMinus, tool).selection;
        for solver in [SolverKind::TrustRegion, SolverKind::LevenbergMarquardt] {
            let input = Stage2Input {
                robot: &robot,
                meas: &meas,
                selection: &sel,
                bounds: &bounds,
                solver,
                settings: Settings::default(),
                objective: kincal::calib::objective::Objective::Distances,
                relax_points_rule: false,
            };
            c.bench_function(
                &format!(
                    "stage2 {name} {} dh- {points} points {}",
                    method.as_str(),
                    solver.as_str()
                ),
                |b| {
                    b.iter(|| black_box(calibrate(&input, Control::default()).unwrap().report.cost))
                },
            );
        }
    }
}

/// Stage 2 on both 3D objectives as N grows: distances are O(N^2) per evaluation, positions O(N).
fn objectives(c: &mut Criterion) {
    let robot = find_preset("HP20D").unwrap();
    let sel = build_model(&robot, ModelKind::DhMinus, true).selection;
    let bounds = BoundSettings::default();
    let mut g = c.benchmark_group("objectives");
    g.sample_size(10);
    for points in [50, 500, 2000, 5000] {
        let meas = data(&robot, Method::ThreeD, points);
        for objective in [Objective::Distances, Objective::Positions] {
            let input = Stage2Input {
                robot: &robot,
                meas: &meas,
                selection: &sel,
                bounds: &bounds,
                solver: SolverKind::TrustRegion,
                settings: Settings::default(),
                objective,
                relax_points_rule: false,
            };
            g.bench_function(
                format!("stage2 HP20D dh- {points} points {}", objective.as_str()),
                |b| {
                    b.iter(|| black_box(calibrate(&input, Control::default()).unwrap().report.cost))
                },
            );
        }
    }
    g.finish();
}

fn stage1(c: &mut Criterion) {
    let robot = find_preset("HP20D").unwrap();
    let meas = data(&robot, Method::ThreeD, 87);
    let names = [
        "a1", "a2", "a3", "d4", "d6", "theta1", "theta2", "theta3", "theta4", "theta5", "theta6",
        "tool_x", "tool_y", "tool_z",
    ];
    let sel = parse_selection(&names, 6).unwrap();
    let bounds = BoundSettings::default();
    let spec = AssessSpec::default();
    let mut g = c.benchmark_group("stage1");
    g.sample_size(20);
    g.bench_function("stage1 HP20D 3d 14 params 50 starts sa", |b| {
        b.iter(|| {
            black_box(
                assess(&robot, &meas, &sel, &bounds, &spec, Control::default())
                    .unwrap()
                    .solutions
                    .len(),
            )
        })
    });
    g.finish();
}

criterion_group!(benches, stage2, objectives, stage1);
criterion_main!(benches);
