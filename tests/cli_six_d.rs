//! `kincal calibrate` on 6D data: `--euler` picks the convention of the orientation columns, and
//! the noise options are checked.

use kincal::calib::kinematics::{Frames, frames_into, rot_x, rot_y, rot_z, tool_rotation};
use kincal::calib::robots::find_preset;
use nalgebra::Matrix3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use std::process::{Command, Output};

fn kincal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(args)
        .output()
        .unwrap()
}

/// `(a, b, c)` with `R = Rx(a) Ry(b) Rz(c)` (radians), away from gimbal lock.
fn xyz_angles(r: &Matrix3<f64>) -> [f64; 3] {
    let b = r[(0, 2)].clamp(-1.0, 1.0).asin();
    [
        (-r[(1, 2)]).atan2(r[(2, 2)]),
        b,
        (-r[(0, 1)]).atan2(r[(0, 0)]),
    ]
}

/// 40 poses of the nominal HP20D with its tool frame as `xyz` Euler angles (degrees).
fn xyz_file(dir: &std::path::Path) -> String {
    let geo = find_preset("HP20D").unwrap().geometry();
    let mut f = Frames::with_joints(6);
    let mut csv = String::from("q1,q2,q3,q4,q5,q6,x,y,z,rx,ry,rz\n");
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..40 {
        let q: Vec<f64> = (0..6).map(|_| rng.gen_range(-45.0..45.0)).collect();
        let qr: Vec<f64> = q.iter().map(|v| v.to_radians()).collect();
        frames_into(&geo, &qr, &mut f);
        let r = tool_rotation(&f, 6, &geo.tool());
        let a = xyz_angles(&r);
        assert!((rot_x(a[0]) * rot_y(a[1]) * rot_z(a[2]) - r).norm() < 1e-9);
        let qs: Vec<String> = q.iter().map(|v| v.to_string()).collect();
        let (p, d) = (f.point, a.map(f64::to_degrees));
        csv += &format!(
            "{},{},{},{},{},{},{}\n",
            qs.join(","),
            p.x,
            p.y,
            p.z,
            d[0],
            d[1],
            d[2]
        );
    }
    let path = dir.join("six_d.csv");
    std::fs::write(&path, csv).unwrap();
    path.display().to_string()
}

fn calibrate(data: &str, extra: &[&str]) -> Output {
    let mut args = vec![
        "calibrate",
        "--robot",
        "HP20D",
        "--data",
        data,
        "--model",
        "dh-",
        "--calibrate-tool",
        "--json",
    ];
    args.extend_from_slice(extra);
    kincal(&args)
}

fn fit_rms(out: &Output) -> f64 {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    v["orientation_fit"]["rms_after_deg"].as_f64().unwrap()
}

#[test]
fn euler_picks_the_convention_and_the_noise_options_are_checked() {
    let dir = tempfile::tempdir().unwrap();
    let data = xyz_file(dir.path());
    // Read as written: the nominal robot fits the frames exactly.
    let right = fit_rms(&calibrate(&data, &["--euler", "xyz"]));
    assert!(right < 1e-6, "xyz: {right} deg");
    // Read as the default zyx, the same numbers are other frames that no tool rotation fits.
    let wrong = fit_rms(&calibrate(&data, &[]));
    assert!(wrong > 1.0, "zyx: {wrong} deg");
    let out = calibrate(&data, &["--euler", "xyz", "--orientation-noise-deg", "0"]);
    assert!(!out.status.success());
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("orientation_noise_deg must be a positive finite number"),
        "{e}"
    );
    let out = calibrate(&data, &["--euler", "yxz"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("zyx"));
}
