//! Criterion benchmark of `calib::plan`: the time to plan 30 and 100 poses (3D, HP20D, DH(-)
//! with the tool, 2000 candidates, random baseline included), and 30 poses of 1D with the
//! encoder proposed.

use criterion::{Criterion, criterion_group, criterion_main};
use kincal::calib::objective::Objective;
use kincal::calib::params::{Method, ModelKind, build_model};
use kincal::calib::plan::{
    DEFAULT_CANDIDATES, DEFAULT_NOISE_MM, Goal, PlanSpec, default_limits, plan,
};
use kincal::calib::robots::find_preset;
use kincal::calib::solve::Control;
use std::hint::black_box;

fn plans(c: &mut Criterion) {
    let robot = find_preset("HP20D").unwrap();
    for (method, points) in [
        (Method::ThreeD, 30),
        (Method::ThreeD, 100),
        (Method::OneD, 30),
    ] {
        let sel = build_model(&robot, ModelKind::DhMinus, method == Method::ThreeD).selection;
        let spec = PlanSpec {
            method,
            objective: Objective::Distances,
            selection: sel,
            goal: Goal::Points(points),
            candidates: DEFAULT_CANDIDATES,
            noise_mm: DEFAULT_NOISE_MM,
            seed: 1,
            limits: default_limits(&robot),
            workspace: None,
            encoder: None,
            curve: false,
        };
        let name = format!("plan {} HP20D {points} poses", method.as_str());
        c.bench_function(&name, |b| {
            b.iter(|| black_box(plan(&robot, &spec, Control::default()).unwrap()))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = plans
}
criterion_main!(benches);
