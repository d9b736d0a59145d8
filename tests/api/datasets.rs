use crate::helpers::{
    csv_1d, csv_3d, error_of, file_part, heavy_csv, heavy_job, id_of, spawn_app, spawn_app_with,
    with_cell,
};
use serde_json::{Value, json};

#[tokio::test]
async fn upload_of_a_3d_csv_body_returns_201_with_its_summary() {
    let app = spawn_app().await;
    let resp = app.upload_csv(&csv_3d(30)).await;
    assert_eq!(resp.status(), 201);
    let loc = resp.headers()["location"].to_str().unwrap().to_owned();
    let body: Value = resp.json().await.unwrap();
    assert_eq!(loc, format!("/api/datasets/{}", id_of(&body)));
    assert_eq!(body["name"], "test");
    assert_eq!(body["kind"], "3d");
    assert_eq!(body["points"], 30);
    assert_eq!(body["joints"], 6);
    assert!(body["created_at"].is_string());
    assert_eq!(app.get_json(&loc).await, body);
}

#[tokio::test]
async fn upload_as_multipart_keeps_the_name_and_the_exact_bytes() {
    let app = spawn_app().await;
    let csv = csv_1d(25);
    let form = reqwest::multipart::Form::new()
        .text("name", "cell 4 encoder")
        .part("file", file_part(&csv, "a.csv"));
    let resp = app.upload_form(form).await;
    assert_eq!(resp.status(), 201);
    let body: Value = resp.json().await.unwrap();
    assert_eq!(body["name"], "cell 4 encoder");
    assert_eq!(body["kind"], "1d");
    let bytes = app
        .get(&format!("/api/datasets/{}/csv", id_of(&body)))
        .await
        .text()
        .await
        .unwrap();
    assert_eq!(bytes, csv);
}

#[tokio::test]
async fn multipart_without_a_name_uses_the_file_name() {
    let app = spawn_app().await;
    let form = reqwest::multipart::Form::new().part("file", file_part(&csv_3d(10), "cell7.csv"));
    let resp = app.upload_form(form).await;
    assert_eq!(resp.status(), 201);
    assert_eq!(resp.json::<Value>().await.unwrap()["name"], "cell7.csv");
}

async fn assert_refused(csv: &str, status: u16, needle: &str) {
    let app = spawn_app().await;
    let resp = app.upload_csv(csv).await;
    assert_eq!(resp.status(), status);
    let msg = error_of(resp).await;
    assert!(msg.contains(needle), "'{msg}' should contain '{needle}'");
    assert_eq!(app.dataset_count().await, 0, "nothing is stored");
}

#[tokio::test]
async fn upload_returns_422_naming_line_and_column_of_a_malformed_number() {
    let csv = with_cell(&csv_3d(10), 2, 1, "12.3.4");
    assert_refused(&csv, 422, "line 3, column 2").await;
}

#[tokio::test]
async fn upload_returns_422_for_a_row_with_a_missing_column() {
    let mut lines: Vec<String> = csv_3d(10).lines().map(str::to_owned).collect();
    let cut = lines[4].rfind(',').unwrap();
    lines[4].truncate(cut);
    assert_refused(&(lines.join("\n") + "\n"), 422, "line 5").await;
}

#[tokio::test]
async fn upload_returns_422_for_nan() {
    let csv = with_cell(&csv_3d(10), 3, 7, "NaN");
    assert_refused(&csv, 422, "line 4, column 8").await;
}

#[tokio::test]
async fn upload_returns_422_for_a_file_with_too_few_rows() {
    let csv: String = csv_3d(2);
    assert_refused(&csv, 422, "").await;
}

#[tokio::test]
async fn upload_returns_422_for_an_empty_body() {
    assert_refused("", 422, "").await;
}

#[tokio::test]
async fn upload_returns_413_beyond_the_limit() {
    let app = spawn_app_with(|a| a.upload_limit = 1000).await;
    let resp = app.upload_csv(&csv_3d(100)).await;
    assert_eq!(resp.status(), 413);
    assert!(error_of(resp).await.contains("limit"));
    let form = reqwest::multipart::Form::new().part("file", file_part(&csv_3d(100), "a.csv"));
    let resp = app.upload_form(form).await;
    assert_eq!(resp.status(), 413);
    assert_eq!(app.dataset_count().await, 0);
}

#[tokio::test]
async fn upload_returns_422_beyond_the_row_limit() {
    let app = spawn_app_with(|a| a.max_rows = 20).await;
    let resp = app.upload_csv(&csv_3d(21)).await;
    assert_eq!(resp.status(), 422);
    assert_eq!(app.dataset_count().await, 0);
}

#[tokio::test]
async fn upload_returns_415_for_json_or_no_content_type() {
    let app = spawn_app().await;
    let resp = app
        .post_raw("/api/datasets", "application/json", b"{}".to_vec())
        .await;
    assert_eq!(resp.status(), 415);
    assert!(error_of(resp).await.contains("text/csv"));
    let resp = app
        .client
        .post(app.url("/api/datasets"))
        .body(csv_3d(10))
        .send()
        .await
        .unwrap();
    assert_eq!(resp.status(), 415);
    assert_eq!(app.dataset_count().await, 0);
}

#[tokio::test]
async fn multipart_without_a_file_field_returns_422() {
    let app = spawn_app().await;
    let resp = app
        .upload_form(reqwest::multipart::Form::new().text("name", "x"))
        .await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("'file'"));
    assert_eq!(app.dataset_count().await, 0);
}

#[tokio::test]
async fn unknown_dataset_ids_return_404() {
    let app = spawn_app().await;
    for path in [
        "/api/datasets/99",
        "/api/datasets/abc",
        "/api/datasets/99/csv",
    ] {
        let resp = app.get(path).await;
        assert_eq!(resp.status(), 404, "{path}");
        assert!(!error_of(resp).await.is_empty());
    }
    assert_eq!(app.delete("/api/datasets/99").await.status(), 404);
}

#[tokio::test]
async fn datasets_are_listed_newest_first_and_can_be_deleted() {
    let app = spawn_app().await;
    let a = app.dataset(&csv_3d(10)).await;
    let b = app.dataset(&csv_1d(10)).await;
    let list = app.get_json("/api/datasets").await;
    let ids: Vec<String> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d["id"].as_str().unwrap().to_owned())
        .collect();
    assert_eq!(ids, vec![b.clone(), a.clone()]);
    assert_eq!(
        app.delete(&format!("/api/datasets/{a}")).await.status(),
        204
    );
    assert_eq!(app.dataset_count().await, 1);
}

#[tokio::test]
async fn a_dataset_used_by_a_running_job_cannot_be_deleted_until_it_ends() {
    let app = spawn_app().await;
    let id = app.dataset(&heavy_csv()).await;
    let job_id = app.submit(heavy_job(&id)).await;
    let resp = app.delete(&format!("/api/datasets/{id}")).await;
    assert_eq!(resp.status(), 409);
    assert!(error_of(resp).await.contains("cancel"));
    app.post_json(&format!("/api/jobs/{job_id}/cancel"), &json!({}))
        .await;
    app.wait_finished(&job_id).await;
    assert_eq!(
        app.delete(&format!("/api/datasets/{id}")).await.status(),
        204
    );
    // The finished job keeps its record.
    assert_eq!(
        app.get_json(&format!("/api/jobs/{job_id}")).await["status"],
        "cancelled"
    );
}
