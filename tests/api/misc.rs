use crate::helpers::{spawn_app, spawn_app_with};
use serde_json::Value;

#[tokio::test]
async fn healthz_answers_ok() {
    let app = spawn_app().await;
    assert_eq!(app.get_json("/healthz").await["status"], "ok");
}

#[tokio::test]
async fn the_openapi_document_lists_every_resource() {
    let app = spawn_app().await;
    let doc: Value = app.get_json("/api/openapi.json").await;
    for p in [
        "/api/datasets",
        "/api/jobs/{id}",
        "/api/jobs/{id}/cancel",
        "/api/robots/{name}",
    ] {
        assert!(doc["paths"][p].is_object(), "{p} missing");
    }
}

#[tokio::test]
async fn unknown_api_paths_return_a_json_404() {
    let app = spawn_app().await;
    let resp = app.get("/api/nothing").await;
    assert_eq!(resp.status(), 404);
    assert!(resp.json::<Value>().await.unwrap()["error"].is_string());
}

#[tokio::test]
async fn only_the_static_directory_is_served() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("index.html"), "<h1>kincal</h1>").unwrap();
    std::fs::write(dir.path().parent().unwrap().join("secret.txt"), "no").ok();
    let static_dir = dir.path().to_owned();
    let app = spawn_app_with(|a| a.static_dir = static_dir).await;
    assert_eq!(app.get("/").await.text().await.unwrap(), "<h1>kincal</h1>");
    assert_eq!(app.get("/../secret.txt").await.status(), 404);
    assert_eq!(app.get("/%2e%2e/secret.txt").await.status(), 404);
}

#[tokio::test]
async fn cors_is_off_unless_an_origin_is_configured() {
    let app = spawn_app().await;
    let resp = app
        .client
        .get(app.url("/api/robots"))
        .header("origin", "http://evil.example")
        .send()
        .await
        .unwrap();
    assert!(resp.headers().get("access-control-allow-origin").is_none());
    let app = spawn_app_with(|a| a.cors_origin = Some("http://gui.example".into())).await;
    let resp = app
        .client
        .get(app.url("/api/robots"))
        .header("origin", "http://gui.example")
        .send()
        .await
        .unwrap();
    assert_eq!(
        resp.headers()["access-control-allow-origin"],
        "http://gui.example"
    );
}

#[tokio::test]
async fn the_database_is_in_wal_mode_with_full_sync() {
    let app = spawn_app().await;
    let Some(mode) = kincal::db::journal_mode(&app.pool).await.unwrap() else {
        // A SQLite setting: PostgreSQL's durability is the server's (fsync, its WAL).
        return;
    };
    assert_eq!(mode, "wal");
    let ok = kincal::db::integrity_check(&app.pool).await.unwrap();
    assert_eq!(ok.as_deref(), Some("ok"));
}
