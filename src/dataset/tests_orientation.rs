//! Orientation columns: conventions, quaternions, and the refusals with their place.

use super::*;
use crate::calib::kinematics::{rot_x, rot_y, rot_z};

/// Six rows of 3D data with the orientation columns `head` and cells `cells(i)`.
fn with_orientation(head: &str, cells: impl Fn(usize) -> String) -> String {
    let mut s = format!("q1,q2,q3,x,y,z,{head}\n");
    for i in 0..6 {
        s += &format!("{},20,-30,{},200,300,{}\n", i * 10, 100 + i, cells(i));
    }
    s
}

fn opts(f: impl FnOnce(&mut ParseOptions)) -> ParseOptions {
    let mut o = ParseOptions::default();
    f(&mut o);
    o
}

fn close(a: &nalgebra::Matrix3<f64>, b: &nalgebra::Matrix3<f64>) -> bool {
    (a - b).norm() < 1e-12
}

#[test]
fn euler_columns_read_in_each_convention_and_quaternions_agree() {
    let text = with_orientation("rx,ry,rz", |i| format!("{},-20,{}", 10 * i, 35));
    let d = parse_csv(text.as_bytes(), 100).unwrap();
    let m = d.measurements();
    let (a, b, c) = (30f64.to_radians(), -20f64.to_radians(), 35f64.to_radians());
    let zyx = rot_z(c) * rot_y(b) * rot_x(a);
    assert!(close(m.rotation[3].as_ref().unwrap(), &zyx));
    let xyz = parse(text.as_bytes(), &opts(|o| o.euler = EulerOrder::Xyz), 100).unwrap();
    let r = xyz.measurements().rotation[3].unwrap();
    assert!(close(&r, &(rot_x(a) * rot_y(b) * rot_z(c))));
    let zyz = parse(text.as_bytes(), &opts(|o| o.euler = EulerOrder::Zyz), 100).unwrap();
    let r = zyz.measurements().rotation[3].unwrap();
    assert!(close(&r, &(rot_z(a) * rot_y(b) * rot_z(c))));
    // Radians follow the angle unit.
    let mut rad = String::from("q1,q2,q3,x,y,z,rx,ry,rz\n");
    for i in 0..6 {
        let a = (10.0 * i as f64).to_radians();
        rad += &format!(
            "{},0.3,-0.5,{},200,300,{a},{b},{c}\n",
            0.1 * i as f64,
            100 + i
        );
    }
    let rd = parse(
        rad.as_bytes(),
        &opts(|o| o.angle_unit = AngleUnit::Rad),
        100,
    )
    .unwrap();
    assert!(close(&rd.measurements().rotation[3].unwrap(), &zyx));
    // The same rotation as a quaternion, and the dataset's own CSV reads back to it.
    let q = nalgebra::UnitQuaternion::from_matrix(&zyx);
    let qt = with_orientation("qw,qx,qy,qz", |_| {
        format!("{},{},{},{}", q.w, q.i, q.j, q.k)
    });
    let dq = parse_csv(qt.as_bytes(), 100).unwrap();
    assert!(close(&dq.measurements().rotation[0].unwrap(), &zyx));
    let back = parse_csv(d.to_csv().as_bytes(), 100).unwrap();
    assert_eq!(back.orientation.as_ref().map(Vec::len), Some(6));
    assert!(close(&back.measurements().rotation[3].unwrap(), &zyx));
}

#[test]
fn a_row_may_omit_its_whole_orientation_but_not_part_of_it() {
    let text = with_orientation("rx,ry,rz", |i| match i {
        2 => ",,".to_string(),
        _ => "1,2,3".to_string(),
    });
    let m = parse_csv(text.as_bytes(), 100).unwrap().measurements();
    assert_eq!(m.rotation_count(), 5);
    assert!(m.rotation[2].is_none());
    let part = with_orientation("rx,ry,rz", |i| match i {
        2 => "1,,3".to_string(),
        _ => "1,2,3".to_string(),
    });
    let e = parse_csv(part.as_bytes(), 100).unwrap_err();
    assert_eq!((e.line, e.column), (Some(4), Some(8)), "{e}");
    assert!(e.message.contains("'ry' is empty"), "{e}");
}

#[test]
fn bad_orientations_are_refused_with_their_place() {
    let refused = |head: &str, cells: &dyn Fn(usize) -> String| {
        let text = with_orientation(head, cells);
        parse_csv(text.as_bytes(), 100).unwrap_err()
    };
    let e = refused("qw,qx,qy,qz", &|i| {
        if i == 4 { "1,0,0,0.1" } else { "1,0,0,0" }.to_string()
    });
    assert_eq!((e.line, e.column), (Some(6), Some(7)), "{e}");
    assert!(e.message.contains("norm 1.004988"), "{e}");
    let e = refused("rx,ry,rz", &|i| {
        if i == 1 { "1,NaN,3" } else { "1,2,3" }.to_string()
    });
    assert_eq!((e.line, e.column), (Some(3), Some(8)), "{e}");
    assert!(e.message.contains("not finite"), "{e}");
    let e = refused("rx,rz", &|_| "1,2".to_string());
    assert_eq!((e.line, e.column), (Some(1), Some(7)), "{e}");
    assert!(e.message.contains("missing orientation column ry"), "{e}");
    let e = refused("rx,ry,rz,qw,qx,qy,qz", &|_| "1,2,3,1,0,0,0".to_string());
    assert!(e.message.contains("not both"), "{e}");
    let e = parse_csv(b"q1,q2,r,rx,ry,rz\n1,2,3,4,5,6\n", 100).unwrap_err();
    assert!(e.message.contains("need 3D data"), "{e}");
}
