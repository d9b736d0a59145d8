//! `kincal calibrate --payload-kg --payload-cog`: the payload behind the compliance's gravity
//! torques, instead of the robot file's.

use super::{ok_json, refused};
use kincal::calib::kinematics::tool_point;
use kincal::calib::robots::{MassSpec, find_preset};
use rand::{Rng, SeedableRng};
use serde_json::Value;

/// Noise-free 3D data of HP20D whose joint 2 bends by 2 deg/kNm under a 12 kg payload 150 mm
/// out along the tool's z.
fn bent_data() -> String {
    let mut spec = find_preset("HP20D").unwrap().to_spec();
    spec.nongeometric = [("c2".to_string(), 2.0)].into();
    spec.payload = Some(MassSpec {
        mass_kg: 12.0,
        x: 0.0,
        y: 0.0,
        z: 150.0,
    });
    let truth = spec.to_robot().unwrap().geometry();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut s = String::from("q1,q2,q3,q4,q5,q6,x,y,z\n");
    for _ in 0..40 {
        let q: [f64; 6] = std::array::from_fn(|_| rng.gen_range(-60.0..60.0));
        let p = tool_point(&truth, &q.map(f64::to_radians));
        let qs: Vec<String> = q.iter().map(|v| format!("{v:.9}")).collect();
        s += &format!("{},{:.9},{:.9},{:.9}\n", qs.join(","), p.x, p.y, p.z);
    }
    s
}

fn c2_of(v: &Value) -> f64 {
    v["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["name"] == "c2")
        .unwrap()["estimate"]
        .as_f64()
        .unwrap()
}

#[test]
fn the_payload_of_the_request_drives_the_compliance_and_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("bent.csv");
    std::fs::write(&data, bent_data()).unwrap();
    let data = data.to_str().unwrap();
    let base = [
        "calibrate",
        "--robot",
        "HP20D",
        "--data",
        data,
        "--params",
        "c2",
        "--json",
    ];
    let with = |extra: &[&str]| {
        let args: Vec<&str> = base.iter().chain(extra).copied().collect();
        ok_json(&args)
    };
    // The right payload recovers the compliance and the data; the robot file's (none: 1 kg at
    // each frame origin) gives another scale and leaves an error.
    let right = with(&["--payload-kg", "12", "--payload-cog", "0,0,150"]);
    assert!((c2_of(&right) - 2.0).abs() < 1e-4, "c2 = {}", c2_of(&right));
    assert!(
        right["rms_after_mm"].as_f64().unwrap() < 1e-5,
        "{}",
        right["rms_after_mm"]
    );
    assert_eq!(right["calibrated_robot"]["payload"]["mass_kg"], 12.0);
    assert_eq!(right["calibrated_robot"]["payload"]["z"], 150.0);
    let none = with(&[]);
    assert!((c2_of(&none) - 2.0).abs() > 0.5, "c2 = {}", c2_of(&none));
    assert!(none["calibrated_robot"].get("payload").is_none());
    let msg = refused(&[&base[..], &["--payload-kg", "-3"]].concat());
    assert!(
        msg.contains("payload mass_kg must not be negative"),
        "{msg}"
    );
    let msg = refused(&[&base[..], &["--payload-kg", "3", "--payload-cog", "-1,2"]].concat());
    assert!(msg.contains("--payload-cog -1,2: expected X,Y,Z"), "{msg}");
    let msg = refused(
        &[
            &base[..],
            &["--payload-kg", "3", "--payload-cog", "0,0,1e9"],
        ]
        .concat(),
    );
    assert!(msg.contains("payload z") && msg.contains("100000"), "{msg}");
}
