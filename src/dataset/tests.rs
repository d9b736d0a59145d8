use super::*;

fn rows3(n: usize) -> String {
    let mut s = String::from("q1,q2,q3,x,y,z\n");
    for i in 0..n {
        s += &format!("{},{},{},{},{},{}\n", i * 10, 20, -30, 100 + i, 200, 300);
    }
    s
}

fn opts(f: impl FnOnce(&mut ParseOptions)) -> ParseOptions {
    let mut o = ParseOptions::default();
    f(&mut o);
    o
}

/// A joints file and a positions file, `(name, text)` each, read as a pair with default options.
fn pair(joints: (&str, &str), positions: (&str, &str)) -> Result<Dataset, DatasetError> {
    parse_paired(
        (joints.0, joints.1.as_bytes()),
        (positions.0, positions.1.as_bytes()),
        &ParseOptions::default(),
        100,
    )
}

#[test]
fn reads_3d_with_bom_and_crlf() {
    let text = format!("\u{feff}{}", rows3(6).replace('\n', "\r\n"));
    let d = parse_csv(text.as_bytes(), 100).unwrap();
    assert_eq!((d.kind, d.joints, d.points()), (Method::ThreeD, 3, 6));
    assert_eq!(d.values[3], 101.0);
    assert_eq!(d.lines, [2, 3, 4, 5, 6, 7]);
}

#[test]
fn names_line_and_column_of_a_bad_number() {
    let text = rows3(6).replace("103,200", "103,abc");
    let e = parse_csv(text.as_bytes(), 100).unwrap_err();
    assert_eq!((e.line, e.column), (Some(5), Some(5)));
    assert!(e.to_string().contains("line 5, column 5"), "{e}");
}

#[test]
fn refuses_nan_missing_columns_and_units() {
    let e = parse_csv(rows3(6).replace("102,200", "NaN,200").as_bytes(), 100).unwrap_err();
    assert_eq!(e.line, Some(4));
    let e = parse_csv(rows3(6).replace("102,200,300", "102,200").as_bytes(), 100).unwrap_err();
    assert!(e.message.contains("fields"), "{e}");
    let e = parse_csv(b"q1,q2,r\n1,2,0.5\n2,3,0.5\n3,4,0.6\n", 100).unwrap_err();
    assert!(
        e.message.contains("radians") || e.message.contains("metres"),
        "{e}"
    );
    let e = parse_csv(rows3(2).as_bytes(), 100).unwrap_err();
    assert!(e.message.contains("too few"), "{e}");
    let e = parse_csv(rows3(8).as_bytes(), 5).unwrap_err();
    assert!(e.message.contains("too many rows"), "{e}");
}

#[test]
fn a_headerless_file_in_metres_with_skipped_columns_is_read_in_mm() {
    let text =
        "10, 20, 30, 0.5, -1.25, 0.001, 0, 0\n11, 21, 31, 0.6, 1, 2, 0, 0\n\n12,22,32,1,1,1,0,0\n";
    let o = opts(|o| {
        o.length_unit = LengthUnit::M;
        o.columns = Some(parse_columns("q1,q2,q3,x,y,z,-,-").unwrap());
    });
    let d = parse(text.as_bytes(), &o, 100).unwrap();
    assert_eq!(d.points(), 3);
    assert_eq!(&d.values[..3], &[500.0, -1250.0, 1.0]);
    assert_eq!(d.lines, [1, 2, 4]);
    assert_eq!(o.converted_from().unwrap().length_unit, LengthUnit::M);
    // The same file with a header line is refused at its first field, saying why.
    let e = parse(format!("q1,q2,q3,x,y,z,a,b\n{text}").as_bytes(), &o, 100).unwrap_err();
    assert_eq!((e.line, e.column), (Some(1), Some(1)));
    assert!(e.message.contains("must not have a header"), "{e}");
}

#[test]
fn a_file_in_mm_read_as_metres_or_degrees_read_as_radians_is_refused() {
    let o = opts(|o| o.length_unit = LengthUnit::M);
    let e = parse(rows3(6).as_bytes(), &o, 100).unwrap_err();
    assert!(e.message.contains("is the file in millimetres"), "{e}");
    let o = opts(|o| o.angle_unit = AngleUnit::Rad);
    let e = parse(rows3(6).as_bytes(), &o, 100).unwrap_err();
    assert!(e.message.contains("beyond +-720 deg"), "{e}");
}

#[test]
fn radians_and_inches_are_converted_to_degrees_and_mm() {
    let text = "q1,q2,x,y,z\n0.5,-1,1,2,3\n1,1,1,1,1\n-1,0.25,2,2,2\n";
    let o = opts(|o| {
        o.angle_unit = AngleUnit::Rad;
        o.length_unit = LengthUnit::In;
    });
    let d = parse(text.as_bytes(), &o, 100).unwrap();
    assert_eq!(d.q_deg[0], 0.5f64.to_degrees());
    assert!(
        (d.values[2] - 76.2).abs() < 1e-12 && d.values[1] == 50.8,
        "{:?}",
        d.values
    );
}

#[test]
fn semicolon_tab_and_whitespace_files_are_detected() {
    let comma = rows3(5);
    let want = parse_csv(comma.as_bytes(), 100).unwrap();
    for sep in [";", "\t", "   "] {
        let text = comma.replace(',', sep);
        let d = parse(text.as_bytes(), &ParseOptions::default(), 100).unwrap();
        assert_eq!(d, want, "delimiter {sep:?}");
    }
    let o = opts(|o| o.delimiter = Some(Delimiter::Semicolon));
    let e = parse(comma.as_bytes(), &o, 100).unwrap_err();
    assert!(e.message.contains("semicolon-separated"), "{e}");
}

#[test]
fn mixed_delimiters_and_missing_columns_name_line_and_column() {
    let text = rows3(6).replace("20,-30,103", "20;-30;103");
    let e = parse_csv(text.as_bytes(), 100).unwrap_err();
    assert_eq!(e.line, Some(5));
    assert!(
        e.column.is_some() && e.message.contains("mixed delimiters"),
        "{e}"
    );
    let text = rows3(6).replace("30,20,-30,103", "30 20,-30,103");
    let e = parse_csv(text.as_bytes(), 100).unwrap_err();
    assert!(
        e.message.contains("mixed delimiters") && e.column.is_some(),
        "{e}"
    );
    let e = parse_csv(rows3(6).replace(",z\n", "\n").as_bytes(), 100).unwrap_err();
    assert!(e.message.contains("missing column z"), "{e}");
    let o = opts(|o| o.columns = Some(parse_columns("q1,q2,q3,x,y").unwrap()));
    let e = parse(b"1,2,3,4,5\n", &o, 100).unwrap_err();
    assert!(
        e.to_string()
            .contains("columns 'q1,q2,q3,x,y': missing column z"),
        "{e}"
    );
    let o = opts(|o| o.columns = Some(parse_columns("q1,q2,q3,x,y,z,w").unwrap()));
    let e = parse(b"1,2,3,4,5,6,7\n", &o, 100).unwrap_err();
    assert!(e.message.contains("unknown column 'w'"), "{e}");
}

#[test]
fn a_pair_of_files_is_read_row_by_row_and_a_row_count_mismatch_is_refused() {
    let joints = "1 2 3\n4 5 6\n7 8 9\n10 11 12\n";
    let pos = "100 200 300\n101 201 301\n102 202 302\n103 203 303\n";
    let d = pair(("j.txt", joints), ("p.txt", pos)).unwrap();
    assert_eq!((d.joints, d.points(), d.values[4]), (3, 4, 201.0));
    let short = "100 200 300\n101 201 301\n102 202 302\n";
    let e = pair(("j.txt", joints), ("p.txt", short)).unwrap_err();
    assert_eq!((e.file.as_deref(), e.line), (Some("j.txt"), Some(4)));
    assert!(e.message.contains("no partner"), "{e}");
    let bad = pos.replace("201 301", "201,301");
    let e = pair(("j.txt", joints), ("p.txt", &bad)).unwrap_err();
    assert_eq!((e.file.as_deref(), e.line), (Some("p.txt"), Some(2)));
    assert!(
        e.to_string().starts_with("p.txt: line 2, column 2: mixed"),
        "{e}"
    );
    let e = pair(("j.txt", joints), ("p.txt", "1 2\n3 4\n5 6\n")).unwrap_err();
    assert!(e.to_string().starts_with("p.txt: line 1:"), "{e}");
}

#[test]
fn a_pair_with_headers_may_carry_labels_in_the_joints_file() {
    let joints = "q1,q2,test\n1,2,step\n3,4,step\n5,6,cube\n";
    let pos = "x,y,z\n100,200,300\n101,201,301\n102,202,302\n";
    let d = pair(("j", joints), ("p", pos)).unwrap();
    assert_eq!(d.test.unwrap(), ["step", "step", "cube"]);
    let no_z = pos
        .replace(",z", "")
        .replace(",300", "")
        .replace(",301", "")
        .replace(",302", "");
    let e = pair(("j", joints), ("p", &no_z)).unwrap_err();
    assert!(e.to_string().contains("missing column z"), "{e}");
}

#[test]
fn repeated_readings_share_a_pose_and_labels_name_their_first_line() {
    let text = "q1,q2,x,y,z\n10,20,100,0,0\n10,20,100.001,0,0\n-0,30,50,0,0\n10,20.0000001,100,0,0\n0,30,50,1,0\n";
    let d = parse_csv(text.as_bytes(), 100).unwrap();
    assert_eq!(d.pose_ids(), [0, 0, 1, 2, 1]);
    assert_eq!(
        d.pose_labels(),
        ["line 2", "line 2", "line 4", "line 5", "line 4"]
    );
}

#[test]
fn to_csv_reads_back_to_the_same_dataset() {
    let text = "10;20;30;0.1234567891234;-1.25;0.001;0;step\n11;21;31;0.6;1;2;0;cube\n12;22;32;1;1;1;0;cube\n";
    let o = opts(|o| {
        o.length_unit = LengthUnit::M;
        o.columns = Some(parse_columns("q1,q2,q3,x,y,z,-,test").unwrap());
    });
    let d = parse(text.as_bytes(), &o, 100).unwrap();
    let back = parse_csv(d.to_csv().as_bytes(), 100).unwrap();
    assert_eq!(
        (back.q_deg.clone(), back.values.clone(), back.test.clone()),
        (d.q_deg, d.values, d.test)
    );
}
