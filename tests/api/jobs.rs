use crate::helpers::{
    TestApp, csv_1d, csv_3d, error_of, heavy_csv, heavy_job, id_of, job, spawn_app, spawn_app_with,
};
use kincal::calib::robots::find_preset;
use kincal::calib::solve::Control;
use kincal::dataset::parse_csv;
use kincal::job::execute::execute;
use kincal::job::prepare::prepare;
use kincal::job::spec::JobSpec;
use serde_json::{Value, json};

/// What `kincal calibrate --json` prints for this request: the same core calls, in process.
fn expected_result(request: &Value, csv: &str) -> Value {
    let mut spec = request.clone();
    let obj = spec.as_object_mut().unwrap();
    obj.remove("dataset_id");
    obj.remove("validation_dataset_id");
    let spec: JobSpec = serde_json::from_value(spec).unwrap();
    let data = parse_csv(csv.as_bytes(), usize::MAX).unwrap();
    let prepared = prepare(&spec, find_preset("HP20D").unwrap(), &data).unwrap();
    let doc = execute(&prepared, Control::default()).unwrap();
    serde_json::to_value(doc).unwrap()
}

async fn full_flow(app: &TestApp, csv: &str, extra: Value) {
    let id = app.dataset(csv).await;
    let resp = app.post_json("/api/jobs", &job(&id, extra)).await;
    assert_eq!(resp.status(), 202);
    let loc = resp.headers()["location"].to_str().unwrap().to_owned();
    let body: Value = resp.json().await.unwrap();
    assert_eq!(body["status"], "queued");
    assert_eq!(loc, format!("/api/jobs/{}", id_of(&body)));
    let done = app
        .wait_finished(body["id"].as_str().unwrap().to_owned())
        .await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["progress"], 1.0);
    assert_eq!(done["attempt"], 1);
    assert!(done["error"].is_null());
    assert!(done["started_at"].is_string() && done["finished_at"].is_string());
    assert!(
        done["request"]["seed"].is_u64(),
        "the seed is stored with the job"
    );
    assert_close(
        &done["result"],
        &expected_result(&done["request"], csv),
        "result",
    );
}

/// The same JSON up to `elapsed_ms` and the last bits of floats (parallel sums may reorder).
fn assert_close(got: &Value, want: &Value, at: &str) {
    match (got, want) {
        (Value::Object(a), Value::Object(b)) => {
            let keys =
                |m: &serde_json::Map<String, Value>| -> Vec<String> { m.keys().cloned().collect() };
            assert_eq!(keys(a), keys(b), "keys of {at}");
            for (k, v) in a {
                if k != "elapsed_ms" {
                    assert_close(v, &b[k], &format!("{at}.{k}"));
                }
            }
        }
        (Value::Array(a), Value::Array(b)) => {
            assert_eq!(a.len(), b.len(), "length of {at}");
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                assert_close(x, y, &format!("{at}[{i}]"));
            }
        }
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-9 * (1.0 + x.abs().max(y.abs())),
                "{at}: {x} vs {y}"
            );
        }
        _ => assert_eq!(got, want, "{at}"),
    }
}

#[tokio::test]
async fn stage_2_of_a_3d_dataset_runs_to_the_cli_result() {
    let app = spawn_app().await;
    full_flow(&app, &csv_3d(30), json!({ "stage": "identify" })).await;
}

#[tokio::test]
async fn stage_2_of_a_1d_dataset_runs_to_the_cli_result() {
    let app = spawn_app().await;
    full_flow(&app, &csv_1d(40), json!({})).await;
}

#[tokio::test]
async fn stage_1_of_a_3d_dataset_runs_to_the_cli_result() {
    let app = spawn_app().await;
    full_flow(
        &app,
        &csv_3d(30),
        json!({ "stage": "assess", "starts": 4, "seed": 5 }),
    )
    .await;
}

#[tokio::test]
async fn stage_1_of_a_1d_dataset_runs_to_the_cli_result() {
    let app = spawn_app().await;
    full_flow(
        &app,
        &csv_1d(40),
        json!({ "stage": "assess", "starts": 4, "seed": 9 }),
    )
    .await;
}

async fn assert_job_refused(app: &TestApp, body: Value, status: u16, needle: &str) {
    let before = app.job_count().await;
    let resp = app.post_json("/api/jobs", &body).await;
    assert_eq!(resp.status(), status, "{body}");
    let msg = error_of(resp).await;
    assert!(msg.contains(needle), "'{msg}' should contain '{needle}'");
    assert_eq!(app.job_count().await, before, "nothing is stored");
}

#[tokio::test]
async fn submit_returns_404_for_an_unknown_robot() {
    let app = spawn_app().await;
    let id = app.dataset(&csv_3d(30)).await;
    let body = json!({ "dataset_id": id, "robot": "R2D2" });
    assert_job_refused(&app, body, 404, "unknown robot 'R2D2'").await;
}

#[tokio::test]
async fn submit_returns_422_without_a_robot() {
    let app = spawn_app().await;
    let id = app.dataset(&csv_3d(30)).await;
    let body = json!({ "dataset_id": id, "model": "dh-" });
    assert_job_refused(&app, body, 422, "robot").await;
}

#[tokio::test]
async fn submit_returns_422_for_an_unknown_parameter() {
    let app = spawn_app().await;
    let id = app.dataset(&csv_3d(30)).await;
    let body = json!({ "dataset_id": id, "robot": "HP20D", "params": ["a1", "zz9"] });
    assert_job_refused(&app, body, 422, "zz9").await;
}

#[tokio::test]
async fn submit_returns_422_for_too_few_points() {
    let app = spawn_app().await;
    let id = app.dataset(&csv_3d(8)).await;
    assert_job_refused(&app, job(&id, json!({})), 422, "points").await;
}

#[tokio::test]
async fn submit_returns_422_naming_an_unknown_field() {
    let app = spawn_app().await;
    let id = app.dataset(&csv_3d(30)).await;
    assert_job_refused(&app, job(&id, json!({ "colour": "red" })), 422, "colour").await;
}

#[tokio::test]
async fn submit_returns_422_for_a_missing_dataset_and_404_for_an_unknown_one() {
    let app = spawn_app().await;
    assert_job_refused(&app, json!({ "robot": "HP20D" }), 422, "dataset_id").await;
    let unknown = "0190f3a0-0000-7000-8000-000000000041";
    let needle = format!("dataset_id: no dataset with id {unknown}");
    assert_job_refused(&app, job(unknown, json!({})), 404, &needle).await;
    // Row ids are internal: an integer names no dataset.
    let body = json!({ "dataset_id": 41, "robot": "HP20D" });
    assert_job_refused(
        &app,
        body,
        422,
        "the UUID string POST /api/datasets returned",
    )
    .await;
    assert_job_refused(
        &app,
        job(-1, json!({ "dataset_id": "x" })),
        422,
        "dataset_id",
    )
    .await;
}

#[tokio::test]
async fn submit_returns_400_for_malformed_json_and_415_without_json_type() {
    let app = spawn_app().await;
    let resp = app
        .post_raw(
            "/api/jobs",
            "application/json",
            b"{\"dataset_id\": 1,".to_vec(),
        )
        .await;
    assert_eq!(resp.status(), 400);
    assert!(error_of(resp).await.contains("JSON"));
    let resp = app
        .post_raw("/api/jobs", "text/plain", b"{}".to_vec())
        .await;
    assert_eq!(resp.status(), 415);
    assert_eq!(app.job_count().await, 0);
}

#[tokio::test]
async fn submit_returns_429_when_the_queue_is_full() {
    let app = spawn_app_with(|a| a.max_queued = 0).await;
    let id = app.dataset(&csv_3d(30)).await;
    assert_job_refused(&app, job(&id, json!({})), 429, "queue is full").await;
}

#[tokio::test]
async fn unknown_job_ids_return_404() {
    let app = spawn_app().await;
    for path in ["/api/jobs/7", "/api/jobs/seven"] {
        let resp = app.get(path).await;
        assert_eq!(resp.status(), 404);
        assert!(error_of(resp).await.contains("no job"));
    }
    let resp = app.post_json("/api/jobs/7/cancel", &json!({})).await;
    assert_eq!(resp.status(), 404);
    assert_eq!(app.delete("/api/jobs/7").await.status(), 404);
}

#[tokio::test]
async fn cancel_stops_a_running_stage_1_job() {
    let app = spawn_app().await;
    let id = app.dataset(&heavy_csv()).await;
    let job_id = app.submit(heavy_job(&id)).await;
    app.wait_status(&job_id, "running").await;
    let resp = app
        .post_json(&format!("/api/jobs/{job_id}/cancel"), &json!({}))
        .await;
    assert_eq!(resp.status(), 200);
    // A poll right after the cancel sees it (no view read before it is served).
    let polled = app.get_json(&format!("/api/jobs/{job_id}")).await;
    assert_eq!(polled["cancel_requested"], true, "{polled}");
    let done = app.wait_finished(&job_id).await;
    assert_eq!(done["status"], "cancelled");
    assert!(done["result"].is_null());
    let resp = app
        .post_json(&format!("/api/jobs/{job_id}/cancel"), &json!({}))
        .await;
    assert_eq!(resp.status(), 409, "a finished job cannot be cancelled");
}

#[tokio::test]
async fn two_stage_1_jobs_run_side_by_side_and_each_cancels_on_its_own() {
    let app = spawn_app().await; // two workers
    let id = app.dataset(&heavy_csv()).await;
    let a = app.submit(heavy_job(&id)).await;
    app.wait_progress(&a).await;
    // The second starts while the first is in full swing; both advance at once, neither waits
    // for the other to run out of work.
    let b = app.submit(heavy_job(&id)).await;
    app.wait_status(&b, "running").await;
    let mut both_advanced = false;
    for _ in 0..3000 {
        let (ja, jb) = (
            app.get_json(&format!("/api/jobs/{a}")).await,
            app.get_json(&format!("/api/jobs/{b}")).await,
        );
        for j in [&ja, &jb] {
            assert_eq!(
                j["status"], "running",
                "one job ended before the other advanced: {j}"
            );
        }
        if jb["progress"].as_f64().unwrap() > 0.0 && ja["progress"].as_f64().unwrap() > 0.0 {
            both_advanced = true;
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    assert!(both_advanced);
    // Cancelling the later one stops it while the first keeps running.
    app.post_json(&format!("/api/jobs/{b}/cancel"), &json!({}))
        .await;
    assert_eq!(app.wait_finished(&b).await["status"], "cancelled");
    assert_eq!(
        app.get_json(&format!("/api/jobs/{a}")).await["status"],
        "running"
    );
    app.post_json(&format!("/api/jobs/{a}/cancel"), &json!({}))
        .await;
    assert_eq!(app.wait_finished(&a).await["status"], "cancelled");
}

#[tokio::test]
async fn jobs_are_listed_newest_first_and_filtered_by_status() {
    let app = spawn_app().await;
    let id = app.dataset(&csv_3d(30)).await;
    let a = app.submit(job(&id, json!({}))).await;
    app.wait_finished(&a).await;
    let heavy = app.dataset(&heavy_csv()).await;
    let b = app.submit(heavy_job(&heavy)).await;
    app.wait_status(&b, "running").await;
    let all = app.get_json("/api/jobs").await;
    let ids: Vec<String> = all
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["id"].as_str().unwrap().to_owned())
        .collect();
    assert_eq!(ids, vec![b.clone(), a.clone()]);
    let ok = app.get_json("/api/jobs?status=succeeded").await;
    assert_eq!(ok.as_array().unwrap().len(), 1);
    assert_eq!(ok[0]["id"], a.as_str());
    assert_eq!(app.get("/api/jobs?status=bogus").await.status(), 400);
    assert_eq!(app.delete(&format!("/api/jobs/{b}")).await.status(), 409);
    app.post_json(&format!("/api/jobs/{b}/cancel"), &json!({}))
        .await;
    app.wait_finished(&b).await;
    assert_eq!(app.delete(&format!("/api/jobs/{a}")).await.status(), 204);
    assert_eq!(app.job_count().await, 1);
}

#[tokio::test]
async fn a_job_can_name_a_robot_object_instead_of_a_preset() {
    let app = spawn_app().await;
    let id = app.dataset(&csv_3d(30)).await;
    let spec = serde_json::to_value(find_preset("HP20D").unwrap().to_spec()).unwrap();
    let job_id = app
        .submit(json!({ "dataset_id": id, "robot": spec, "model": "dh-" }))
        .await;
    assert_eq!(app.wait_finished(&job_id).await["status"], "succeeded");
}

#[tokio::test]
async fn a_validation_dataset_is_checked_at_submission_and_reported_in_the_result() {
    let app = spawn_app().await;
    let cal = app.dataset(&csv_3d(30)).await;
    let val = app.dataset(&csv_3d(12)).await;
    let one_d = app.dataset(&csv_1d(12)).await;
    // A validation set of the other kind is judged too: the calibrated geometry is what is
    // validated (radii with the encoder located anew). A Stage 1 job takes none at all.
    let id = app
        .submit(job(&cal, json!({ "validation_dataset_id": one_d })))
        .await;
    let done = app.wait_finished(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["result"]["validation"]["kind"], "1d");
    let body = job(
        &cal,
        json!({ "validation_dataset_id": val, "stage": "assess", "starts": 4 }),
    );
    assert_job_refused(&app, body, 422, "validation").await;
    let unknown = "0190f3a0-0000-7000-8000-000000000077";
    let body = job(&cal, json!({ "validation_dataset_id": unknown }));
    let needle = format!("validation_dataset_id: no dataset with id {unknown}");
    assert_job_refused(&app, body, 404, &needle).await;
    let id = app
        .submit(job(&cal, json!({ "validation_dataset_id": val })))
        .await;
    let done = app.wait_finished(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["validation_dataset_id"], val);
    assert!(done["result"]["validation"].is_object());
}

#[tokio::test]
async fn sixteen_clients_submitting_at_once_are_all_queued_while_the_queue_has_room() {
    // One compute slot: the submissions' checks take turns for it instead of getting 503.
    let app = spawn_app_with(|a| a.max_sync_compute = Some(1)).await;
    let ds = app.dataset(&csv_3d(87)).await;
    let body = job(&ds, json!({}));
    let sends = (0..16).map(|_| app.client.post(app.url("/api/jobs")).json(&body).send());
    let answers = futures::future::join_all(sends).await;
    let statuses: Vec<u16> = answers
        .iter()
        .map(|r| r.as_ref().unwrap().status().as_u16())
        .collect();
    assert!(statuses.iter().all(|&s| s == 202), "{statuses:?}");
    assert_eq!(app.job_count().await, 16);
}

/// `?wait=` answers once the job ends (one request instead of a polling loop), or with the job
/// as it is when the time is up.
#[tokio::test]
async fn a_get_with_wait_answers_when_the_job_ends_or_the_time_is_up() {
    let app = spawn_app().await;
    let ds = app.dataset(&csv_3d(30)).await;
    let id = app.submit(job(&ds, json!({}))).await;
    let done = app.get_json(&format!("/api/jobs/{id}?wait=30")).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert!(done["result"].is_object());
    // A job that runs until cancelled: the wait ends with the job still going.
    let heavy = app.dataset(&heavy_csv()).await;
    let long = app.submit(heavy_job(&heavy)).await;
    let going = app.get_json(&format!("/api/jobs/{long}?wait=0.3")).await;
    assert!(
        going["status"] == "queued" || going["status"] == "running",
        "{going}"
    );
    // A cancel ends the wait.
    let (cancel_path, wait_path) = (
        format!("/api/jobs/{long}/cancel"),
        format!("/api/jobs/{long}?wait=30"),
    );
    let empty = json!({});
    let (waited, cancelled) = tokio::join!(
        app.get_json(&wait_path),
        app.post_json(&cancel_path, &empty)
    );
    assert!(cancelled.status().is_success());
    assert!(
        waited["status"] == "cancelled" || waited["status"] == "running",
        "{waited}"
    );
    let ended = app.get_json(&format!("/api/jobs/{long}?wait=30")).await;
    assert_eq!(ended["status"], "cancelled", "{ended}");
    for bad in ["31", "-1", "soon", ""] {
        let resp = app.get(&format!("/api/jobs/{id}?wait={bad}")).await;
        assert_eq!(resp.status(), 400, "wait={bad}");
    }
    let nothing = app
        .get("/api/jobs/0190f3a0-0000-7000-8000-000000000041?wait=1")
        .await;
    assert_eq!(nothing.status(), 404);
}
