//! Uploads of files in other layouts: units, delimiters, headerless columns, pairs of files.

use crate::helpers::{TestApp, error_of, file_part, id_of, job, spawn_app};
use serde_json::{Value, json};

const REAL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/real");
const MECA_COLUMNS: &str = "q1,q2,q3,q4,q5,q6,x,y,z,-,-,-";

fn real(rel: &str) -> String {
    let p = std::path::Path::new(REAL).join(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| {
        panic!(
            "{}: {e}; these tests need the real data sets in ../shared/data/real",
            p.display()
        )
    })
}

fn meca_large() -> String {
    real("meca500-faro-2023-06/raw/data_calibration__CAL00004_Right_Large160_Output.csv")
}

async fn upload(app: &TestApp, query: &str, body: &str) -> reqwest::Response {
    app.post_raw(
        &format!("/api/datasets?{query}"),
        "text/csv",
        body.as_bytes().to_vec(),
    )
    .await
}

async fn robot_job(app: &TestApp, dataset: &str) -> Value {
    let robot: Value = serde_json::from_str(&real("meca500-faro-2023-06/robot.json")).unwrap();
    let id = app
        .submit(job(dataset, json!({"robot": robot, "model": "dh-"})))
        .await;
    let done = app.wait_finished(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    done
}

#[tokio::test]
async fn a_raw_file_in_metres_without_a_header_is_stored_with_what_it_was_converted_from() {
    need_shared_data!();
    let app = spawn_app().await;
    let q = format!("name=raw&length_unit=m&columns={MECA_COLUMNS}");
    let resp = upload(&app, &q, &meca_large()).await;
    assert_eq!(resp.status(), 201);
    let d: Value = resp.json().await.unwrap();
    assert_eq!(d["points"], 276);
    assert_eq!(
        d["converted_from"],
        json!({"length_unit": "m", "angle_unit": "deg"})
    );
    assert_eq!(d["columns"].as_array().unwrap().len(), 12);
    assert_eq!(d["paired"], false);
    // The stored file reads back converted, in kincal's own format.
    let csv = app
        .get(&format!("/api/datasets/{}/csv", id_of(&d)))
        .await
        .text()
        .await
        .unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("q1,q2,q3,q4,q5,q6,x,y,z"));
    let x: f64 = lines
        .next()
        .unwrap()
        .split(',')
        .nth(6)
        .unwrap()
        .parse()
        .unwrap();
    assert!((x + 522.87).abs() < 1e-9, "{x}");
    // A job on the raw upload equals one on its conversion.
    let back = app.dataset(&csv).await;
    let plain = app.get_json(&format!("/api/datasets/{back}")).await;
    assert_eq!(plain["converted_from"], Value::Null);
    let (a, b) = (
        robot_job(&app, d["id"].as_str().unwrap()).await,
        robot_job(&app, &back).await,
    );
    assert_eq!(a["result"]["parameters"], b["result"]["parameters"]);
    assert_eq!(a["result"]["points"], 276);
}

#[tokio::test]
async fn a_joints_file_and_a_positions_file_upload_as_one_dataset() {
    need_shared_data!();
    let app = spawn_app().await;
    let form = reqwest::multipart::Form::new()
        .part(
            "joints",
            file_part(
                &real("abb-irb120-faro/raw/4-DataProcess__Input__measured_joints.txt"),
                "joints.txt",
            ),
        )
        .part(
            "positions",
            file_part(
                &real("abb-irb120-faro/raw/4-DataProcess__Input__measured_SMR_1.txt"),
                "smr1.txt",
            ),
        );
    let resp = app.upload_form(form).await;
    assert_eq!(resp.status(), 201);
    let d: Value = resp.json().await.unwrap();
    assert_eq!(
        (d["points"].as_i64(), d["paired"].as_bool()),
        (Some(1000), Some(true))
    );
    assert_eq!(d["name"], "joints.txt");
    let csv = app
        .get(&format!("/api/datasets/{}/csv", id_of(&d)))
        .await
        .text()
        .await
        .unwrap();
    assert_eq!(csv.lines().count(), 1001);
    assert!(
        csv.lines()
            .nth(1)
            .unwrap()
            .ends_with(",2641.549557,162.2137892,-7.852214157")
    );
}

async fn assert_refused(app: &TestApp, resp: reqwest::Response, needles: &[&str]) -> Value {
    assert_eq!(resp.status(), 422);
    let body: Value = resp.json().await.unwrap();
    let msg = body["error"].as_str().unwrap();
    for n in needles {
        assert!(msg.contains(n), "'{msg}' should contain '{n}'");
    }
    assert_eq!(app.dataset_count().await, 0, "nothing is stored");
    body
}

fn pair(joints: &str, positions: &str) -> reqwest::multipart::Form {
    reqwest::multipart::Form::new()
        .part("joints", file_part(joints, "j.txt"))
        .part("positions", file_part(positions, "p.txt"))
}

#[tokio::test]
async fn inconsistent_layouts_return_422_naming_file_line_and_column_and_store_nothing() {
    need_shared_data!();
    let app = spawn_app().await;
    let joints: String = (0..20)
        .map(|i| format!("{} 20 -30 {i} 40 5\n", i * 7))
        .collect();
    let pos: String = (0..20).map(|i| format!("{} 200 300\n", 1000 + i)).collect();
    let short: String = pos.lines().take(19).map(|l| format!("{l}\n")).collect();
    let b = assert_refused(
        &app,
        app.upload_form(pair(&joints, &short)).await,
        &["no partner"],
    )
    .await;
    assert_eq!(
        (b["file"].as_str(), b["line"].as_u64()),
        (Some("joints"), Some(20))
    );
    let mixed = pos.replacen("1003 200 300", "1003;200;300", 1);
    let b = assert_refused(
        &app,
        app.upload_form(pair(&joints, &mixed)).await,
        &["mixed delimiters"],
    )
    .await;
    assert_eq!(
        (b["file"].as_str(), b["line"].as_u64(), b["column"].as_u64()),
        (Some("positions"), Some(4), Some(1))
    );
    let q = "length_unit=m&columns=q1,q2,q3,q4,q5,q6,x,y,-,-,-,-";
    assert_refused(
        &app,
        upload(&app, q, &meca_large()).await,
        &["missing column z"],
    )
    .await;
    let q = format!("length_unit=m&columns={MECA_COLUMNS}");
    let bad = meca_large().replacen(", 0, 0, 0", "; 0; 0; 0", 1);
    let b = assert_refused(
        &app,
        upload(&app, &q, &bad).await,
        &["line 1, column 9", "mixed delimiters"],
    )
    .await;
    assert_eq!(b["column"], 9);
    assert_refused(
        &app,
        upload(&app, "length_unit=ft", &meca_large()).await,
        &["length_unit", "'ft'"],
    )
    .await;
    assert_refused(
        &app,
        upload(&app, "angle_unit=grad", &meca_large()).await,
        &["'grad'"],
    )
    .await;
    assert_refused(
        &app,
        upload(&app, "delimiter=pipe", &meca_large()).await,
        &["'pipe'"],
    )
    .await;
    let form = reqwest::multipart::Form::new().part("joints", file_part(&joints, "j.txt"));
    assert_refused(&app, app.upload_form(form).await, &["'positions'"]).await;
    let msg = error_of(upload(&app, "", &meca_large()).await).await;
    assert!(
        msg.contains("columns"),
        "a headerless file without columns says how: {msg}"
    );
}

#[tokio::test]
async fn a_job_validated_on_a_file_with_a_test_column_reports_each_test() {
    let app = spawn_app().await;
    let data = app.dataset(&crate::helpers::csv_3d(40)).await;
    let val = crate::helpers::csv_3d(24);
    let mut lines = val.lines();
    let mut tagged = format!("{},test\n", lines.next().unwrap());
    for (i, l) in lines.enumerate() {
        tagged += &format!("{l},{}\n", ["step", "cube", "roll"][i % 3]);
    }
    let val = app.dataset(&tagged).await;
    let id = app
        .submit(job(&data, json!({"validation_dataset_id": val})))
        .await;
    let done = app.wait_finished(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let t = done["result"]["validation"]["per_test"]
        .as_array()
        .unwrap()
        .clone();
    let names: Vec<&str> = t.iter().map(|t| t["test"].as_str().unwrap()).collect();
    assert_eq!(names, ["step", "cube", "roll"]);
    assert!(
        t.iter()
            .all(|t| t["points"] == 8 && t["nominal"]["mean"].as_f64().unwrap() > 0.0)
    );
    let html = app
        .get(&format!("/api/jobs/{id}/report"))
        .await
        .text()
        .await
        .unwrap();
    assert!(html.contains("Validation per test") && html.contains("roll (8 points)"));
    // The verdict comes first and reads the 24 held-out rows against their six joints.
    let verdict = html.split("<h2>Stage 2").next().unwrap();
    assert!(
        verdict.contains("<h2>Verdict</h2>") && verdict.contains("on 24 held-out points"),
        "{verdict}"
    );
    assert_eq!(
        verdict.matches("<figure class=\"small\">").count(),
        6,
        "{verdict}"
    );
}

#[tokio::test]
async fn a_joints_file_with_one_positions_file_per_reflector_calibrates_every_target() {
    need_shared_data!();
    let app = spawn_app().await;
    let raw = |f: &str| {
        real(&format!(
            "abb-irb120-faro/raw/4-DataProcess__Input__{f}.txt"
        ))
    };
    let mut form = reqwest::multipart::Form::new()
        .part("joints", file_part(&raw("measured_joints"), "joints.txt"));
    for k in 1..=3 {
        form = form.part(
            "positions",
            file_part(&raw(&format!("measured_SMR_{k}")), &format!("smr{k}.txt")),
        );
    }
    let resp = app.upload_form(form).await;
    assert_eq!(resp.status(), 201);
    let d: Value = resp.json().await.unwrap();
    assert_eq!(d["points"], 3000);
    let id = d["id"].as_str().unwrap().to_owned();
    // Stored as sent; read back in kincal's format, pose by pose with a target column.
    let csv = app
        .get(&format!("/api/datasets/{id}/csv"))
        .await
        .text()
        .await
        .unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 3001);
    assert!(lines[0].ends_with(",target"), "{}", lines[0]);
    assert!(lines[2].ends_with(",2"), "{}", lines[2]);

    let robot: Value = serde_json::from_str(&real("abb-irb120-faro/robot_smr1.json")).unwrap();
    let jid = app
        .submit(job(
            &id,
            json!({"robot": robot, "model": "dh-", "calibrate_tool": true, "objective": "positions"}),
        ))
        .await;
    let done = app.wait_finished(&jid).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    let r = &done["result"];
    let names: Vec<&str> = r["parameters"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["name"].as_str().unwrap())
        .collect();
    for n in ["tool_z", "tool2_x", "tool2_y", "tool2_z", "tool3_z"] {
        assert!(names.contains(&n), "{n} in {names:?}");
    }
    assert_eq!(r["targets"].as_array().unwrap().len(), 3);
    assert_eq!(
        r["calibrated_robot"]["targets"].as_array().unwrap().len(),
        2
    );
    // The 18 poses with a glitched base reflector are the only suspects the screen may name,
    // and a suspect names its target and its line of the joints file.
    for o in r["outliers"].as_array().unwrap() {
        assert!(o["line"].as_u64().unwrap() <= 1000, "{o}");
    }
    // Exports carry the extra targets' offsets.
    let export = app
        .get(&format!("/api/jobs/{jid}/export?format=csv"))
        .await
        .text()
        .await
        .unwrap();
    assert!(export.contains("\ntool3_z,mm,"), "{export}");

    // A parameter of a fourth target is refused by name.
    let resp = app
        .post_json(
            "/api/jobs",
            &job(
                &id,
                json!({"robot": robot, "model": null, "params": ["a2", "tool4_x"]}),
            ),
        )
        .await;
    let status = resp.status();
    let e = error_of(resp).await;
    assert_eq!(status, 422, "{e}");
    assert!(e.contains("tool4_x") && e.contains("3 targets"), "{e}");
}
