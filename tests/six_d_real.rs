//! Real 6D data from the IRB120's three reflectors (`../shared/data/real/abb-irb120-faro`):
//! row `i` of every file is the same pose, so the reflectors form a rigid triad whose frame is
//! an orientation measurement (x toward reflector 2, z = x cross (reflector 3 - reflector 1),
//! y = z cross x), at reflector 1's position. Fitted with the tool's rotation, the held-out
//! orientation error must fall to at most 0.1x nominal's (nominal does not know the triad's
//! rotation on the tool), and the held-out position error must stay within 1.1x of a 3D-only
//! positions fit of the same poses.

#[macro_use]
#[path = "support/shared_data.rs"]
mod shared_data;

use kincal::calib::objective::rotation_angles;
use kincal::calib::robots::{Robot, RobotSpec};
use kincal::calib::solve::Control;
use kincal::dataset::{Dataset, parse_csv};
use kincal::job::execute::execute;
use kincal::job::prepare::prepare;
use kincal::job::spec::JobSpec;
use nalgebra::{Matrix3, Vector3};
use serde_json::{Value, json};

fn read(name: &str) -> Vec<u8> {
    let p = std::path::Path::new(shared_data::REAL_DATA)
        .join("abb-irb120-faro")
        .join(name);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn robot() -> Robot {
    let spec: RobotSpec = serde_json::from_slice(&read("robot_smr1.json")).unwrap();
    spec.to_robot().unwrap()
}

/// Reflector 1's rows with the triad's frame as `rx, ry, rz` (degrees, `R = Rz Ry Rx`), or
/// without it (`six_d` false: the same poses, positions only).
fn triad(part: &str, six_d: bool) -> Dataset {
    let parse = |k: usize| parse_csv(&read(&format!("smr{k}_{part}.csv")), usize::MAX).unwrap();
    let (d1, d2, d3) = (parse(1), parse(2), parse(3));
    let p = |d: &Dataset, i: usize| Vector3::from_column_slice(&d.values[3 * i..3 * i + 3]);
    let mut csv = String::from("q1,q2,q3,q4,q5,q6,x,y,z");
    csv += if six_d { ",rx,ry,rz\n" } else { "\n" };
    for i in 0..d1.points() {
        assert_eq!(d1.q_row(i), d2.q_row(i));
        assert_eq!(d1.q_row(i), d3.q_row(i));
        let (a, b, c) = (p(&d1, i), p(&d2, i), p(&d3, i));
        let x = (b - a).normalize();
        let z = x.cross(&(c - a)).normalize();
        let y = z.cross(&x);
        let r = Matrix3::from_columns(&[x, y, z]);
        let q: Vec<String> = d1.q_row(i).iter().map(|v| v.to_string()).collect();
        csv += &format!("{},{},{},{}", q.join(","), a.x, a.y, a.z);
        if six_d {
            let e = rotation_angles(&r).map(f64::to_degrees);
            csv += &format!(",{},{},{}", e[0], e[1], e[2]);
        }
        csv += "\n";
    }
    parse_csv(csv.as_bytes(), usize::MAX).unwrap()
}

fn run(cal: &Dataset, val: &Dataset, request: Value) -> Value {
    let spec: JobSpec = serde_json::from_value(request).unwrap();
    let job = prepare(&spec, robot(), cal)
        .unwrap()
        .with_validation(val.clone())
        .unwrap();
    serde_json::to_value(execute(&job, Control::default()).unwrap()).unwrap()
}

#[test]
fn the_irb120_triad_calibrates_its_orientation_and_keeps_its_positions() {
    need_shared_data!();
    let request = json!({
        "robot": "ABB-IRB120-SMR1", "model": "dh-", "calibrate_tool": true,
        "objective": "positions",
    });
    let six = run(
        &triad("data", true),
        &triad("validate", true),
        request.clone(),
    );
    let three = run(&triad("data", false), &triad("validate", false), request);
    let names = |d: &Value| -> Vec<String> {
        d["parameters"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["name"].as_str().unwrap().to_string())
            .collect()
    };
    assert!(
        names(&six).contains(&"tool_rz".to_string()),
        "{:?}",
        names(&six)
    );
    assert!(!names(&three).contains(&"tool_rz".to_string()));
    let o = &six["validation"]["orientation"];
    let (nom, cal) = (
        o["nominal"]["rms_deg"].as_f64().unwrap(),
        o["calibrated"]["rms_deg"].as_f64().unwrap(),
    );
    let (p6, p3) = (
        six["validation"]["calibrated"]["rms"].as_f64().unwrap(),
        three["validation"]["calibrated"]["rms"].as_f64().unwrap(),
    );
    eprintln!(
        "IRB120 triad: held-out orientation RMS nominal {nom:.4} deg, calibrated {cal:.4} deg (max {:.4}); position RMS 6D {p6:.4} mm, 3D-only {p3:.4} mm",
        o["calibrated"]["max_deg"]
    );
    assert!(
        cal <= 0.1 * nom,
        "orientation {cal} deg against nominal {nom} deg"
    );
    assert!(
        p6 <= 1.1 * p3,
        "position {p6} mm against the 3D-only fit's {p3} mm"
    );
}
