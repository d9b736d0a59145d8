//! A Stage 2 job run through the job layer with a held-out set, for the tests on real data.
//! Included with `#[path = "support/held_out.rs"] mod held_out;`.

use kincal::calib::robots::Robot;
use kincal::calib::solve::Control;
use kincal::dataset::Dataset;
use kincal::job::execute::execute;
use kincal::job::prepare::prepare;
use kincal::job::spec::JobSpec;
use serde_json::Value;

/// Runs the job `request` on `cal` and returns its document with the validation on `val`.
pub fn run(robot: &Robot, cal: &Dataset, val: &Dataset, request: Value) -> Value {
    let spec: JobSpec = serde_json::from_value(request).unwrap();
    let job = prepare(&spec, robot.clone(), cal)
        .unwrap()
        .with_validation(val.clone())
        .unwrap();
    serde_json::to_value(execute(&job, Control::default()).unwrap()).unwrap()
}

/// The calibrated model's RMS error on the held-out set, mm.
pub fn rms(doc: &Value) -> f64 {
    doc["validation"]["calibrated"]["rms"].as_f64().unwrap()
}
