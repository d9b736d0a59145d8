//! `POST /api/models`: every model of a robot, built by the server for the GUI's grid.

use crate::helpers::{error_of, spawn_app};
use kincal::calib::robots::find_preset;
use serde_json::{Value, json};

fn model<'a>(v: &'a Value, kind: &str, tool: bool) -> &'a Value {
    v["models"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["model"] == kind && m["calibrate_tool"] == tool)
        .unwrap_or_else(|| panic!("no {kind} tool={tool} in {v}"))
}

fn names(v: &Value) -> Vec<&str> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap())
        .collect()
}

fn reason<'a>(m: &'a Value, param: &str) -> Option<&'a str> {
    m["frozen"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["param"] == param)
        .map(|f| f["reason"].as_str().unwrap())
}

#[tokio::test]
async fn a_preset_gets_every_model_with_a_reason_for_each_frozen_parameter() {
    let app = spawn_app().await;
    let resp = app
        .post_json("/api/models", &json!({ "robot": "hp20d" }))
        .await;
    assert_eq!(resp.status(), 200);
    let v: Value = resp.json().await.unwrap();
    assert_eq!(v["robot"], "HP20D");
    assert_eq!(v["targets"], 1);
    assert_eq!(v["models"].as_array().unwrap().len(), 6);
    let all = names(&v["parameters"]);
    // The geometry (Table 3.1), then the non-geometric group: c1..c6 and h{i}_s{k}, h{i}_c{k}
    // for k = 1, 2, frozen in every model until selected.
    assert_eq!(all.len(), 4 * 6 + 6 + 6 + 6 * 4);
    assert_eq!(all[30..33], ["c1", "c2", "c3"]);
    assert_eq!(all[36..40], ["h1_s1", "h1_c1", "h1_s2", "h1_c2"]);
    assert!(
        reason(model(&v, "dh", true), "c2")
            .unwrap()
            .contains("non-geometric")
    );
    for m in v["models"].as_array().unwrap() {
        assert_eq!(
            m["params"].as_array().unwrap().len() + m["frozen"].as_array().unwrap().len(),
            all.len()
        );
    }
    // Table 3.2: DH(-) with the tool.
    let dh_minus = model(&v, "dh-", true);
    assert_eq!(
        names(&dh_minus["params"]),
        [
            "a1", "a2", "theta2", "a3", "theta3", "d4", "theta4", "theta5", "tool_x", "tool_y",
            "tool_z"
        ]
    );
    assert!(reason(dh_minus, "theta1").unwrap().contains("base axis"));
    // The same selection as GET /api/robots/{name} shows.
    let r = app.get_json("/api/robots/HP20D").await;
    let same = r["models"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["model"] == "dh-" && m["calibrate_tool"] == true)
        .unwrap();
    assert_eq!(same["params"], dh_minus["params"]);
}

#[tokio::test]
async fn a_robot_given_whole_is_built_without_being_stored() {
    let app = spawn_app().await;
    let mut spec = serde_json::to_value(find_preset("HP20D").unwrap().to_spec()).unwrap();
    spec["name"] = json!("unsaved arm");
    // a2 = 0: DH(-) does not perturb a zero length.
    spec["joints"][1]["a"] = json!(0.0);
    let resp = app
        .post_json("/api/models", &json!({ "robot": spec, "targets": 3 }))
        .await;
    assert_eq!(resp.status(), 200);
    let v: Value = resp.json().await.unwrap();
    let dh_minus = model(&v, "dh-", false);
    assert!(reason(dh_minus, "a2").unwrap().contains("zero-valued"));
    // Targets 2 and 3 have no offset in the robot: placed from the data, always estimated.
    let estimated = names(&dh_minus["params"]);
    assert!(estimated.contains(&"tool3_x"), "{estimated:?}");
    assert!(reason(dh_minus, "tool_x").is_some());
    assert_eq!(
        app.get("/api/robots/unsaved%20arm").await.status(),
        404,
        "nothing is stored"
    );
}

#[tokio::test]
async fn bad_model_requests_say_what_is_wrong() {
    let app = spawn_app().await;
    let unknown = app
        .post_json("/api/models", &json!({ "robot": "no such arm" }))
        .await;
    assert_eq!(unknown.status(), 404);
    assert!(
        error_of(unknown)
            .await
            .contains("unknown robot 'no such arm'")
    );
    let targets = app
        .post_json("/api/models", &json!({ "robot": "MH6", "targets": 40 }))
        .await;
    assert_eq!(targets.status(), 422);
    assert!(error_of(targets).await.contains("targets: 40"));
    let extra = app
        .post_json("/api/models", &json!({ "robot": "MH6", "kind": "3D" }))
        .await;
    assert_eq!(extra.status(), 422);
    assert!(error_of(extra).await.contains("kind"));
}
