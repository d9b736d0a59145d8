use crate::helpers::{csv_3d, error_of, spawn_app_with};

#[tokio::test]
async fn writes_without_the_token_return_401_and_store_nothing() {
    let app = spawn_app_with(|a| a.token = Some("s3cret".into())).await;
    let anon = app
        .client
        .post(app.url("/api/datasets"))
        .header("content-type", "text/csv");
    let resp = anon.body(csv_3d(10)).send().await.unwrap();
    assert_eq!(resp.status(), 401);
    assert_eq!(resp.headers()["www-authenticate"], "Bearer");
    assert!(error_of(resp).await.contains("Bearer"));
    let wrong = app
        .client
        .post(app.url("/api/datasets"))
        .header("content-type", "text/csv");
    let resp = wrong
        .bearer_auth("s3cre")
        .body(csv_3d(10))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 401);
    let resp = app
        .client
        .delete(app.url("/api/jobs/1"))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 401);
    assert_eq!(app.dataset_count().await, 0, "reads need no token");
    // The helper sends the configured token.
    assert_eq!(app.upload_csv(&csv_3d(10)).await.status(), 201);
    assert_eq!(app.dataset_count().await, 1);
}
