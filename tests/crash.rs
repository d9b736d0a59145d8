//! SIGKILL the server while a Stage 1 job runs, start it again on the same database: the job
//! finishes exactly once, earlier datasets and results are intact, and the file is sound. The
//! killed run's lease must expire first (startup recovers only expired leases), so it is short.
//! Run on a SQLite file and on PostgreSQL (`KINCAL_TEST_PG`, see tests/scale.rs).

mod server;

use serde_json::{Value, json};
use server::{csv_3d, finished, get, pg_database, start_server, wait_until};
use std::path::Path;
use std::process::Command;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_killed_mid_run_finishes_exactly_once_after_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("kincal.db");
    let db = killed_mid_run(&db).await;
    let ok = kincal::db::integrity_check(&db).await.unwrap();
    assert_eq!(ok.as_deref(), Some("ok"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_killed_mid_run_finishes_exactly_once_after_a_restart_on_postgresql() {
    let Some(pg) = pg_database().await else {
        return;
    };
    killed_mid_run(Path::new(&pg)).await;
}

/// The server killed while a Stage 1 job runs on `db`, and started again: everything checked
/// through the API and in the database after a graceful stop; the database, opened.
async fn killed_mid_run(db: &Path) -> kincal::db::Db {
    let c = reqwest::Client::new();
    // Enough points and starts that Stage 1 runs for seconds, so the kill lands mid-run.
    let csv = csv_3d(60, 3);

    let (mut server, url) = start_server(db, &["--lease-secs", "2"], false);
    let ds: Value = c
        .post(format!("{url}/api/datasets?name=cell"))
        .header("content-type", "text/csv")
        .body(csv.clone())
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let ds_id = ds["id"].as_str().unwrap().to_owned();
    let submit = |body: Value| {
        let c = c.clone();
        let url = url.clone();
        async move {
            let r: Value = c
                .post(format!("{url}/api/jobs"))
                .json(&body)
                .send()
                .await
                .unwrap()
                .json()
                .await
                .unwrap();
            r["id"].as_str().expect("job accepted").to_owned()
        }
    };
    let early = submit(json!({ "dataset_id": ds_id, "robot": "HP20D", "model": "dh-" })).await;
    let early_done = wait_until(&c, &format!("{url}/api/jobs/{early}"), finished).await;
    assert_eq!(early_done["status"], "succeeded");

    let long = submit(
        json!({ "dataset_id": ds_id, "robot": "HP20D", "model": "dh-",
                              "stage": "assess", "starts": 1000, "seed": 1 }),
    )
    .await;
    let job_url = format!("{url}/api/jobs/{long}");
    let seen = wait_until(&c, &job_url, |j| {
        finished(j) || (j["status"] == "running" && j["progress"].as_f64() > Some(0.0))
    })
    .await;
    assert_eq!(
        seen["status"], "running",
        "the job must still run when the server is killed"
    );
    server.0.kill().unwrap(); // SIGKILL
    server.0.wait().unwrap();

    let (mut server, url) = start_server(db, &["--lease-secs", "1"], false);
    let job_url = format!("{url}/api/jobs/{long}");
    let done = wait_until(&c, &job_url, finished).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["attempt"], 2, "one killed attempt, one that finished");
    assert_eq!(done["result"]["stage"], "assess");
    assert_eq!(done["result"]["starts"], 1000);

    let jobs = get(&c, &format!("{url}/api/jobs")).await;
    assert_eq!(
        jobs.as_array().unwrap().len(),
        2,
        "no job lost or duplicated"
    );
    let early_again = get(&c, &format!("{url}/api/jobs/{early}")).await;
    assert_eq!(
        early_again["result"], early_done["result"],
        "earlier result intact"
    );
    let bytes = c
        .get(format!("{url}/api/datasets/{ds_id}/csv"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert_eq!(bytes, csv, "dataset intact");

    // Graceful stop (SIGTERM), then the database.
    let pid = server.0.id().to_string();
    Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(
        server.0.wait().unwrap().success(),
        "SIGTERM stops the server cleanly"
    );
    let at: kincal::db::Location = db.to_str().unwrap().parse().unwrap();
    let db = kincal::db::connect(&at).await.unwrap();
    let t = kincal::db::jobs::tally(&db).await.unwrap();
    assert_eq!((t.jobs, t.results, t.attempts), (2, 2, 3));
    db
}
