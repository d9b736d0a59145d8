use crate::helpers::{csv_3d, error_of, spawn_app};
use kincal::calib::robots::find_preset;
use serde_json::{Value, json};

fn custom(name: &str) -> Value {
    let mut spec = serde_json::to_value(find_preset("HP20D").unwrap().to_spec()).unwrap();
    spec["name"] = json!(name);
    spec
}

#[tokio::test]
async fn presets_are_listed_with_their_model_selections() {
    let app = spawn_app().await;
    let list = app.get_json("/api/robots").await;
    assert!(
        list.as_array()
            .unwrap()
            .iter()
            .any(|r| r["name"] == "HP20D")
    );
    let r = app.get_json("/api/robots/hp20d").await;
    assert_eq!(r["name"], "HP20D");
    assert_eq!(r["source"], "preset");
    let models = r["models"].as_array().unwrap();
    assert_eq!(models.len(), 4);
    assert!(
        models
            .iter()
            .any(|m| m["model"] == "dh--" && m["calibrate_tool"] == true)
    );
    assert!(models[0]["params"].as_array().unwrap().len() > 3);
    assert!(models[0]["frozen"][0]["reason"].is_string());
}

#[tokio::test]
async fn a_saved_robot_is_found_by_any_case_and_usable_in_jobs() {
    let app = spawn_app().await;
    let resp = app.post_json("/api/robots", &custom("Cell 7 arm")).await;
    assert_eq!(resp.status(), 201);
    assert_eq!(resp.headers()["location"], "/api/robots/Cell%207%20arm");
    let r = app.get_json("/api/robots/cell%207%20ARM").await;
    assert_eq!(r["source"], "saved");
    let id = app.dataset(&csv_3d(30)).await;
    let job = app
        .submit(json!({ "dataset_id": id, "robot": "cell 7 arm", "model": "dh--" }))
        .await;
    assert_eq!(app.wait_finished(&job).await["status"], "succeeded");
}

#[tokio::test]
async fn saving_a_robot_twice_or_under_a_preset_name_returns_409() {
    let app = spawn_app().await;
    assert_eq!(
        app.post_json("/api/robots", &custom("x1")).await.status(),
        201
    );
    assert_eq!(
        app.post_json("/api/robots", &custom("X1")).await.status(),
        409
    );
    assert_eq!(
        app.post_json("/api/robots", &custom("mh6")).await.status(),
        409
    );
    assert_eq!(
        app.get_json("/api/robots").await.as_array().unwrap().len(),
        5
    );
}

#[tokio::test]
async fn an_invalid_robot_returns_422_and_is_not_saved() {
    let app = spawn_app().await;
    let mut spec = custom("bad");
    spec["joints"] = json!([]);
    let resp = app.post_json("/api/robots", &spec).await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("joints"));
    let mut spec = custom("bad");
    spec["wheels"] = json!(4);
    let resp = app.post_json("/api/robots", &spec).await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("wheels"));
    assert_eq!(app.get("/api/robots/bad").await.status(), 404);
}

#[tokio::test]
async fn an_unknown_robot_returns_404() {
    let app = spawn_app().await;
    let resp = app.get("/api/robots/R2D2").await;
    assert_eq!(resp.status(), 404);
    assert!(error_of(resp).await.contains("R2D2"));
}
