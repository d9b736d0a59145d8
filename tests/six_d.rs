//! 6D measurements (positions and tool orientations): simulated recovery of DH errors and a
//! tool rotation error with noise, and the held-out orientation error at the noise level.

use kincal::calib::kinematics::{
    Frames, Geometry, ParamKind, frames_into, rot_x, rot_y, rot_z, tool_rotation,
};
use kincal::calib::objective::rotation_angles;
use kincal::calib::params::{ModelKind, build_model, build_model_for};
use kincal::calib::robots::find_preset;
use kincal::calib::solve::Control;
use kincal::dataset::{Dataset, parse_csv};
use kincal::docs::ResultDoc;
use kincal::job::execute::execute;
use kincal::job::prepare::prepare;
use kincal::job::spec::JobSpec;
use nalgebra::{Matrix3, Rotation3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde_json::{Value, json};

const NOISE_MM: f64 = 0.02;
const NOISE_DEG: f64 = 0.01;

/// The measuring device's frame: measured `m = R^T (p - t)`, `M = R^T R_tool`.
fn device() -> (Matrix3<f64>, Vector3<f64>) {
    (
        rot_z(0.3) * rot_y(0.1) * rot_x(-0.2),
        Vector3::new(1500.0, -200.0, 300.0),
    )
}

/// `poses` random configurations of the truth, each measured `repeats` times with noise, as
/// kincal's CSV with `rx, ry, rz` (degrees, `R = Rz Ry Rx`).
fn measure(truth: &Geometry, poses: usize, repeats: usize, rng: &mut ChaCha8Rng) -> Dataset {
    let (rd, td) = device();
    let pos = Normal::new(0.0, NOISE_MM).unwrap();
    let ang = Normal::new(0.0, NOISE_DEG.to_radians()).unwrap();
    let ranges = [90.0, 50.0, 50.0, 120.0, 80.0, 150.0];
    let mut csv = String::from("q1,q2,q3,q4,q5,q6,x,y,z,rx,ry,rz\n");
    let mut f = Frames::with_joints(6);
    for _ in 0..poses {
        let q: Vec<f64> = ranges.iter().map(|r: &f64| rng.gen_range(-r..*r)).collect();
        let qr: Vec<f64> = q.iter().map(|v| v.to_radians()).collect();
        frames_into(truth, &qr, &mut f);
        let rt = tool_rotation(&f, 6, &truth.tool());
        for _ in 0..repeats {
            let noise = Vector3::from_fn(|_, _| pos.sample(rng));
            let m = rd.transpose() * (f.point - td) + noise;
            let w = Vector3::from_fn(|_, _| ang.sample(rng));
            let meas = rd.transpose() * rt * Rotation3::new(w).into_inner();
            let a = rotation_angles(&meas).map(f64::to_degrees);
            let qs: Vec<String> = q.iter().map(|v| v.to_string()).collect();
            csv += &format!(
                "{},{},{},{},{},{},{}\n",
                qs.join(","),
                m.x,
                m.y,
                m.z,
                a[0],
                a[1],
                a[2]
            );
        }
    }
    parse_csv(csv.as_bytes(), usize::MAX).unwrap()
}

fn run(cal: &Dataset, val: &Dataset, request: Value) -> Value {
    run_doc(cal, val, request).0
}

fn run_doc(cal: &Dataset, val: &Dataset, request: Value) -> (Value, ResultDoc) {
    let spec: JobSpec = serde_json::from_value(request).unwrap();
    let robot = find_preset("HP20D").unwrap();
    let job = prepare(&spec, robot, cal)
        .unwrap()
        .with_validation(val.clone())
        .unwrap();
    let doc = execute(&job, Control::default()).unwrap();
    (serde_json::to_value(&doc).unwrap(), doc)
}

#[test]
fn dh_errors_and_a_tool_rotation_are_recovered_from_6d_data_within_3_standard_errors() {
    let robot = find_preset("HP20D").unwrap();
    // With orientations the tool's angles are part of the model; with positions they are not.
    let six = build_model_for(&robot, ModelKind::DhMinus, true, true).selection;
    let three = build_model(&robot, ModelKind::DhMinus, true).selection;
    for k in [ParamKind::ToolRx, ParamKind::ToolRy, ParamKind::ToolRz] {
        assert!(six.kinds.contains(&k) && !three.kinds.contains(&k), "{k:?}");
    }
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let mut truth = robot.geometry();
    for k in &six.kinds {
        let e = match k {
            ParamKind::ToolRx => 0.3f64.to_radians(),
            ParamKind::ToolRy => (-0.2f64).to_radians(),
            ParamKind::ToolRz => 0.5f64.to_radians(),
            k if k.is_angle() => rng.gen_range(-0.05f64..0.05).to_radians(),
            _ => rng.gen_range(-0.5..0.5),
        };
        truth.values[k.index(6)] += e;
    }
    let cal = measure(&truth, 120, 1, &mut rng);
    let val = measure(&truth, 30, 2, &mut rng);
    assert!(cal.orientation.is_some());
    let (doc, result) = run_doc(
        &cal,
        &val,
        json!({"robot": "HP20D", "model": "dh-", "calibrate_tool": true}),
    );
    // The text report shows the orientation figures apart from the positions'.
    let text = kincal::docs::render::text::table(&result);
    assert!(text.contains("orientation error (120 rows) RMS"), "{text}");
    let ResultDoc::Identify(d) = &result else {
        panic!("a Stage 2 result")
    };
    let summary = kincal::docs::render::text::summary(d.validation.as_ref().unwrap());
    assert!(
        summary.contains("held-out orientation error (60 rows)"),
        "{summary}"
    );
    let iso = "ISO 9283 orientation accuracy over 30 repeated poses";
    assert!(summary.contains(iso), "{summary}");
    assert_eq!(
        doc["objective"], "positions",
        "6D data defaults to positions"
    );
    let params = doc["parameters"].as_array().unwrap();
    assert_eq!(params.len(), six.len());
    let mut worst = 0.0f64;
    for p in params {
        let name = p["name"].as_str().unwrap();
        let k = ParamKind::parse(name, 6).unwrap();
        let want = k.to_user(truth.values[k.index(6)]);
        let (got, se) = (
            p["estimate"].as_f64().unwrap(),
            p["std_error"].as_f64().unwrap(),
        );
        assert!(se > 0.0 && se.is_finite(), "{name}: standard error {se}");
        worst = worst.max((got - want).abs() / se);
        assert!(
            (got - want).abs() <= 3.0 * se,
            "{name}: estimate {got}, truth {want}, {:.2} standard errors",
            (got - want) / se
        );
    }
    // The fit's residuals are at the noise level (positions in mm, orientations apart).
    let fit = &doc["orientation_fit"];
    assert_eq!(fit["rows"], 120);
    let noise_angle = 3f64.sqrt() * NOISE_DEG;
    assert!(
        fit["rms_after_deg"].as_f64().unwrap() < 1.3 * noise_angle,
        "{fit}"
    );
    assert!(doc["rms_after_mm"].as_f64().unwrap() < 1.3 * 3f64.sqrt() * NOISE_MM);
    // Held out: orientation error at the noise level, far below nominal's.
    let v = &doc["validation"];
    let o = &v["orientation"];
    assert_eq!(o["rows"], 60);
    let (nom, calib) = (
        o["nominal"]["rms_deg"].as_f64().unwrap(),
        o["calibrated"]["rms_deg"].as_f64().unwrap(),
    );
    eprintln!(
        "6D sim: {} terms, worst {worst:.2} SE; held-out orientation RMS nominal {nom:.4} deg, calibrated {calib:.5} deg; position RMS {:.4} mm",
        params.len(),
        v["calibrated"]["rms"]
    );
    assert!(
        calib < 1.5 * noise_angle,
        "held-out orientation RMS {calib} deg"
    );
    assert!(
        nom > 10.0 * calib,
        "nominal {nom} deg, calibrated {calib} deg"
    );
    assert!(v["calibrated"]["rms"].as_f64().unwrap() < 1.5 * 3f64.sqrt() * NOISE_MM);
    // ISO 9283 orientation accuracy over the repeated poses, at the noise level too.
    let iso = &o["iso9283_calibrated"];
    assert_eq!(iso["poses"].as_array().unwrap().len(), 30);
    for ap in iso["ap_abc_max_deg"].as_array().unwrap() {
        assert!(ap.as_f64().unwrap() < 4.0 * NOISE_DEG, "{iso}");
    }
    let nominal_ap = o["iso9283_nominal"]["ap_abc_max_deg"].as_array().unwrap();
    assert!(
        nominal_ap.iter().any(|a| a.as_f64().unwrap() > 0.1),
        "{nominal_ap:?}"
    );
}

#[test]
fn noise_options_must_be_positive_and_6d_data_refuses_the_distances_objective() {
    let robot = find_preset("HP20D").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let cal = measure(&robot.geometry(), 40, 1, &mut rng);
    let refused = |req: Value| {
        let spec: JobSpec = serde_json::from_value(req).unwrap();
        prepare(&spec, robot.clone(), &cal).unwrap_err().to_string()
    };
    let base = json!({"robot": "HP20D", "model": "dh-", "calibrate_tool": true});
    let with = |k: &str, v: Value| {
        let mut r = base.clone();
        r[k] = v;
        r
    };
    let e = refused(with("orientation_noise_deg", json!(0.0)));
    assert!(
        e.contains("orientation_noise_deg must be a positive finite"),
        "{e}"
    );
    let e = refused(with("position_noise_mm", json!(-1.0)));
    assert!(
        e.contains("position_noise_mm must be a positive finite"),
        "{e}"
    );
    let e = refused(with("objective", json!("distances")));
    assert!(e.contains("only the positions objective"), "{e}");
}

#[test]
fn auto_chooses_on_6d_data_and_starts_the_tool_rotation_from_it() {
    let robot = find_preset("HP20D").unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut truth = robot.geometry();
    truth.values[ParamKind::ToolRz.index(6)] += 20f64.to_radians();
    truth.values[ParamKind::Theta(2).index(6)] += 0.05f64.to_radians();
    let cal = measure(&truth, 80, 1, &mut rng);
    let val = measure(&truth, 20, 1, &mut rng);
    let doc = run(&cal, &val, json!({"robot": "HP20D", "model": "auto"}));
    assert!(doc["auto"].is_object(), "no auto section: {doc}");
    let o = &doc["validation"]["orientation"];
    let (nom, calib) = (
        o["nominal"]["rms_deg"].as_f64().unwrap(),
        o["calibrated"]["rms_deg"].as_f64().unwrap(),
    );
    eprintln!("6D auto: held-out orientation RMS nominal {nom:.4} deg, calibrated {calib:.4} deg");
    assert!(nom > 19.0, "nominal {nom}");
    assert!(
        calib < 0.01 * nom,
        "calibrated {calib} deg against nominal {nom} deg"
    );
    // The held-out orientation error falls to the noise level (0.01 deg per axis).
    assert!(calib < 0.03, "calibrated {calib} deg");
}
