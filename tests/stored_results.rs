//! Result documents stored by an earlier version (`tests/fixtures/results/*.json`, written by
//! `kincal calibrate --json` before the documents were typed) still load into `docs::ResultDoc`,
//! write back the same JSON, and render the same table, validation summary, HTML report,
//! exports, corrections and validation as that version did (`golden/`, saved with them).

use kincal::calib::robots::{Robot, find_preset};
use kincal::docs::render::html::{ReportJob, job_report};
use kincal::docs::{ResultDoc, Stage2Doc};
use kincal::job::post::{self, ExportFormat, TargetSpec};
use serde_json::{Value, json};
use std::path::PathBuf;
use utoipa::OpenApi;

const FIXTURES: [(&str, &str, Option<&str>); 4] = [
    ("stage2_3d", "MH5-Hi", Some("validation_3d.csv")),
    ("stage2_auto", "MH5-Hi", Some("validation_3d.csv")),
    ("stage2_1d", "HP20D", Some("validation_1d.csv")),
    ("stage1", "MH5-Hi", None),
];

fn dir() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/results"
    ))
}

fn read(name: &str) -> String {
    std::fs::read_to_string(dir().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn golden(name: &str) -> String {
    read(&format!("golden/{name}"))
}

fn load(name: &str) -> (Value, ResultDoc) {
    let text = read(&format!("{name}.json"));
    let doc = ResultDoc::from_json(&text).unwrap_or_else(|e| panic!("{name} does not load: {e}"));
    let plain: ResultDoc = serde_json::from_str(&text).unwrap();
    assert_eq!(
        plain, doc,
        "{name}: serde's tagged reading agrees with from_json"
    );
    (serde_json::from_str(&text).unwrap(), doc)
}

fn stage2(doc: &ResultDoc) -> &Stage2Doc {
    doc.stage2().expect("a Stage 2 fixture")
}

fn robot(name: &str) -> Robot {
    find_preset(name).unwrap()
}

/// Two JSON texts with the same content (field order aside).
fn same_json(got: &str, want: &str, what: &str) {
    let (g, w): (Value, Value) = (
        serde_json::from_str(got).unwrap_or_else(|e| panic!("{what}: {e}: {got}")),
        serde_json::from_str(want).unwrap(),
    );
    assert_eq!(g, w, "{what} differs from what the earlier version wrote");
}

#[test]
fn stored_results_load_and_write_back_the_same_json() {
    for (name, _, _) in FIXTURES {
        let (stored, doc) = load(name);
        let written = serde_json::to_value(&doc).unwrap();
        assert_eq!(
            written, stored,
            "{name}: the document does not write back as it was stored"
        );
        let stage = stored["stage"].as_str().unwrap();
        match (&doc, stage) {
            (ResultDoc::Identify(_), "identify") | (ResultDoc::Assess(_), "assess") => {}
            _ => panic!("{name}: stage {stage} read as the wrong document"),
        }
    }
}

#[test]
fn the_table_summary_and_report_render_as_before_from_a_stored_result() {
    for (name, robot_name, _) in FIXTURES {
        let (_, doc) = load(name);
        assert_eq!(
            kincal::docs::render::text::table(&doc),
            golden(&format!("{name}.table.txt")),
            "{name}: table"
        );
        if let Some(v) = doc.stage2().and_then(|d| d.validation.as_ref()) {
            assert_eq!(
                kincal::docs::render::text::summary(v),
                golden(&format!("{name}.summary.txt")),
                "{name}: validation summary"
            );
        }
        // The envelope the golden report was rendered with.
        let job = ReportJob {
            id: "7".into(),
            status: "succeeded".into(),
            created_at: Some("2026-12-13 10:00:00".into()),
            finished_at: Some("2026-12-13 10:00:01".into()),
            error: None,
            model: Some("dh-".into()),
            params: None,
            result: Some(doc),
            joints: None,
        };
        let report = job_report(&job);
        let file = format!("{name}.report.html");
        // The report is the one rendering that changes on purpose (a better layout): with
        // KINCAL_BLESS_REPORTS=1 the goldens are rewritten, to be reviewed in the diff.
        if std::env::var_os("KINCAL_BLESS_REPORTS").is_some() {
            std::fs::write(dir().join("golden").join(&file), &report).unwrap();
        }
        assert_eq!(report, golden(&file), "{name}: report ({robot_name})");
    }
}

#[test]
fn exports_corrections_and_validation_from_a_stored_result_match_the_earlier_version() {
    let targets: Vec<TargetSpec> = serde_json::from_value(json!([
        {"x": 450.0, "y": 100.0, "z": 400.0},
        {"x": 450.0, "y": 100.0, "z": 400.0, "rx": 180.0, "ry": 0.0, "rz": 0.0,
         "seed": [0.0, 10.0, -10.0, 0.0, -60.0, 0.0]},
        {"q": [10.0, 20.0, -30.0, 5.0, -40.0, 15.0]}
    ]))
    .unwrap();
    let mut checked = 0;
    for (name, robot_name, val) in FIXTURES {
        let (_, doc) = load(name);
        let Some(d) = doc.stage2() else { continue };
        let robot = robot(robot_name);
        for f in ["json", "csv", "urdf", "pulses"] {
            let want = golden(&format!("{name}.export.{f}"));
            let (want_mime, want_body) = want.split_once('\n').unwrap();
            match post::export(d, &robot, ExportFormat::parse(f).unwrap()) {
                Ok((mime, body)) => {
                    assert_eq!(mime, want_mime, "{name} {f}");
                    if mime == "application/json" {
                        same_json(&body, want_body, &format!("{name} export {f}"));
                    } else {
                        assert_eq!(body, want_body, "{name} export {f}");
                    }
                }
                Err(e) => {
                    assert_eq!(want_mime, "error", "{name} {f}: {e}");
                    assert_eq!(e.to_string(), want_body, "{name} {f}");
                }
            }
            checked += 1;
        }
        let c = post::correct(d, &robot, &targets).unwrap();
        same_json(
            &serde_json::to_string(&c).unwrap(),
            &golden(&format!("{name}.correct.json")),
            &format!("{name} correction"),
        );
        let data = kincal::dataset::parse_csv(read(val.unwrap()).as_bytes(), usize::MAX).unwrap();
        let v = post::validate(d, &robot, &data).unwrap();
        same_json(
            &serde_json::to_string(&v).unwrap(),
            &golden(&format!("{name}.validate.json")),
            &format!("{name} validation"),
        );
        // The validation computed again equals the one stored with the result (stage2_auto was
        // validated on the split without the test and pose columns).
        if name != "stage2_auto" {
            assert_eq!(d.validation.as_ref(), Some(&v), "{name}");
        }
    }
    assert_eq!(checked, 12, "three Stage 2 fixtures, four formats each");
}

#[test]
fn a_result_without_the_fields_added_later_still_loads_and_exports() {
    let (mut stored, _) = load("stage2_3d");
    let obj = stored.as_object_mut().unwrap();
    for key in [
        "objective",
        "targets",
        "outlier_screen",
        "outliers",
        "dropped_lines",
        "drop_outliers",
        "warnings",
        "validation",
        "elapsed_ms",
    ] {
        obj.remove(key);
    }
    let doc: ResultDoc = serde_json::from_value(stored).unwrap();
    let d = stage2(&doc);
    assert_eq!(d.objective, "distances");
    assert!(d.targets.is_empty() && d.outliers.is_empty() && d.warnings.is_empty());
    let (_, urdf) = post::export(d, &robot("MH5-Hi"), ExportFormat::Urdf).unwrap();
    assert_eq!(
        urdf,
        golden("stage2_3d.export.urdf").split_once('\n').unwrap().1
    );
    let table = kincal::docs::render::text::table(&doc);
    assert!(
        table.starts_with("Stage 2 calibration tr of MH5-Hi (3d method)"),
        "{table}"
    );
    assert!(!table.contains("outliers:"), "{table}");
}

#[test]
fn a_document_that_is_not_a_result_is_refused_with_the_field_named() {
    let (mut stored, _) = load("stage2_3d");
    stored["rms_after_mm"] = json!("small");
    let e = serde_json::from_value::<ResultDoc>(stored)
        .unwrap_err()
        .to_string();
    assert!(e.contains("invalid type: string \"small\""), "{e}");
    let e = serde_json::from_value::<ResultDoc>(json!({"stage": "plan"}))
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown variant `plan`"), "{e}");
    let (stored, _) = load("stage1");
    let doc: ResultDoc = serde_json::from_value(stored).unwrap();
    assert!(
        doc.stage2().is_none(),
        "a Stage 1 document is no Stage 2 one"
    );
}

/// The job result the API declares is a result document (either stage) or a plan.
#[test]
fn the_openapi_document_declares_a_job_result_as_one_of_the_two_stages() {
    let doc = serde_json::to_value(kincal::http::openapi::ApiDoc::openapi()).unwrap();
    let schemas = &doc["components"]["schemas"];
    // `JobView` flattens its metadata, so its own properties sit in an `allOf` part.
    let view = &schemas["JobView"];
    let own = view["allOf"]
        .as_array()
        .into_iter()
        .flatten()
        .chain([view])
        .find_map(|part| part["properties"].get("result"))
        .unwrap_or_else(|| panic!("JobView has no result property: {view}"));
    assert!(
        own.to_string().contains("#/components/schemas/JobResult"),
        "JobView.result: {own}"
    );
    // A calibration's document, or a plan job's plan.
    let job_result = schemas["JobResult"].to_string();
    for want in [
        "#/components/schemas/ResultDoc",
        "#/components/schemas/PlanResponse",
    ] {
        assert!(
            job_result.contains(want),
            "JobResult lacks {want}: {job_result}"
        );
    }
    let one_of = schemas["ResultDoc"]["oneOf"].as_array().expect("oneOf");
    assert_eq!(one_of.len(), 2, "{one_of:?}");
    let text = schemas["ResultDoc"].to_string();
    for want in ["Stage2Doc", "Stage1Doc", "\"identify\"", "\"assess\""] {
        assert!(text.contains(want), "ResultDoc lacks {want}: {text}");
    }
    for name in [
        "ValidationDoc",
        "Validation3dDoc",
        "CalibratedRobot",
        "DhTableDoc",
        "PulsesDoc",
        "CorrectionDoc",
        "OutlierScreen",
        "AutoDoc",
    ] {
        assert!(schemas.get(name).is_some(), "no schema {name}");
    }
}
