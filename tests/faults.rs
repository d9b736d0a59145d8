//! Faults of the queue and of storage, against the release binary (as tests/crash.rs does):
//! two processes on one database, graceful restarts then a crash, a full disk (a small tmpfs,
//! mounted here: the tests run as root, in CI too) and a read-only database file.

mod server;

use serde_json::{Value, json};
use server::{csv_3d, finished, get, start_server, start_worker, submit, upload, wait_until};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// A tmpfs of `mb` MB mounted on a fresh directory, unmounted on drop.
struct Tmpfs {
    dir: PathBuf,
    _parent: tempfile::TempDir,
}

impl Tmpfs {
    fn mount(mb: u32) -> Option<Tmpfs> {
        let parent = tempfile::tempdir().unwrap();
        let dir = parent.path().join("fs");
        std::fs::create_dir(&dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={mb}m"), "tmpfs"])
            .arg(&dir)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            eprintln!("SKIPPED: cannot mount a tmpfs here (needs root or CAP_SYS_ADMIN)");
            return None;
        }
        Some(Tmpfs {
            dir,
            _parent: parent,
        })
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.dir).status();
    }
}

/// A Stage 1 job long enough (seconds) for a fault to land while it runs.
fn long_job(ds: &str, starts: u32) -> Value {
    json!({ "dataset_id": ds, "robot": "HP20D", "model": "dh-", "stage": "assess",
            "starts": starts, "seed": 1 })
}

fn computing(j: &Value) -> bool {
    finished(j) || (j["status"] == "running" && j["progress"].as_f64() > Some(0.0))
}

/// Uploads a dataset and starts a long job; returns (dataset id, job URL path) once it runs.
async fn start_long_job(c: &reqwest::Client, url: &str, starts: u32) -> (String, String) {
    let r = upload(c, url, &csv_3d(60, 3)).await;
    assert_eq!(r.status(), 201);
    let ds = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let r = submit(c, url, &long_job(&ds, starts)).await;
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let path = format!("/api/jobs/{id}");
    let seen = wait_until(c, &format!("{url}{path}"), computing).await;
    assert_eq!(seen["status"], "running", "the job must still run");
    (ds, path)
}

/// (claims, crashes) of a job, read from the file.
async fn counts(db: &Path, id: &str) -> (i64, i64) {
    let db = kincal::db::connect(&kincal::db::Location::File(db.to_owned()))
        .await
        .unwrap();
    let row = kincal::db::jobs::id_of(&db, id).await.unwrap().unwrap();
    let tries = kincal::db::jobs::tries(&db, row).await.unwrap().unwrap();
    db.close().await;
    (tries.claims, tries.crashes)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_second_process_on_the_same_database_does_not_steal_a_live_job() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("kincal.db");
    let c = reqwest::Client::new();
    let lease = ["--lease-secs", "1"];
    let (first, url_a) = start_server(&db, &lease, false);
    let (_, path) = start_long_job(&c, &url_a, 1000).await;

    // The second process recovers at startup and sweeps every half lease: it must leave the
    // first one's live lease alone (before: attempt 1 -> 2 at once).
    let (second, url_b) = start_server(&db, &lease, false);
    let j = get(&c, &format!("{url_b}{path}")).await;
    assert_eq!(
        (j["status"].as_str(), j["attempt"].as_i64()),
        (Some("running"), Some(1)),
        "the job still runs in the first process once the second is up: {j}"
    );
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(4) {
        let j = get(&c, &format!("{url_b}{path}")).await;
        assert_eq!(j["attempt"], 1, "the second process took the job: {j}");
        if finished(&j) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let done = wait_until(&c, &format!("{url_a}{path}"), finished).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["attempt"], 1, "one run, in the first process");
    second.stop();
    first.stop();
    let id = path.rsplit('/').next().unwrap();
    assert_eq!(
        counts(&db, id).await,
        (1, 0),
        "claimed once, never recovered"
    );
}

/// An API-only node (`serve --workers 0`) queues; `kincal worker` processes on the same database
/// run the jobs. SIGTERM hands a worker's running job back (its attempt given back), another
/// worker takes it, a cancel through the API reaches it, and it runs the next job to the end.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_api_only_node_and_worker_processes_share_one_database() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("kincal.db");
    let c = reqwest::Client::new();
    let lease = ["--lease-secs", "1.5"];
    let (api, url) = start_server(&db, &["--workers", "0", "--lease-secs", "1.5"], false);
    let r = upload(&c, &url, &csv_3d(60, 3)).await;
    assert_eq!(r.status(), 201);
    let ds = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let r = submit(&c, &url, &long_job(&ds, 1000)).await;
    assert_eq!(r.status(), 202);
    let job = format!("{url}{}", r.headers()["location"].to_str().unwrap());
    tokio::time::sleep(Duration::from_millis(1500)).await;
    assert_eq!(
        get(&c, &job).await["status"],
        "queued",
        "the API node runs no job"
    );

    let first = start_worker(&db, &lease);
    let seen = wait_until(&c, &job, computing).await;
    assert_eq!(seen["status"], "running", "{seen}");
    first.stop();
    // Another process's write shows within `job_views::FRESH` (50 ms).
    tokio::time::sleep(Duration::from_millis(100)).await;
    let back = get(&c, &job).await;
    assert_eq!(
        (back["status"].as_str(), back["attempt"].as_i64()),
        (Some("queued"), Some(0)),
        "SIGTERM hands the job back and gives its attempt back: {back}"
    );

    let second = start_worker(&db, &lease);
    let seen = wait_until(&c, &job, computing).await;
    assert_eq!(seen["status"], "running", "{seen}");
    let r = c.post(format!("{job}/cancel")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let done = wait_until(&c, &job, finished).await;
    assert_eq!(
        done["status"], "cancelled",
        "the worker process saw the cancel: {done}"
    );

    let r = submit(
        &c,
        &url,
        &json!({ "dataset_id": ds, "robot": "HP20D", "model": "dh-" }),
    )
    .await;
    assert_eq!(r.status(), 202);
    let short = format!("{url}{}", r.headers()["location"].to_str().unwrap());
    let done = wait_until(&c, &short, finished).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(done["attempt"], 1);
    second.stop();
    api.stop();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn graceful_restarts_then_a_crash_cost_the_job_one_attempt() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("kincal.db");
    let c = reqwest::Client::new();
    // With --max-attempts 2, two graceful restarts and a crash failed the job before.
    let args = ["--lease-secs", "1", "--max-attempts", "2"];
    let (server, url) = start_server(&db, &args, false);
    let (_, path) = start_long_job(&c, &url, 1000).await;
    server.stop(); // first graceful restart
    let (server, url) = start_server(&db, &args, false);
    let j = wait_until(&c, &format!("{url}{path}"), computing).await;
    assert_eq!(j["status"], "running", "the job must still run: {j}");
    assert_eq!(
        j["attempt"], 1,
        "a graceful hand-back gives its attempt back"
    );
    server.stop(); // second graceful restart
    let (server, url) = start_server(&db, &args, false);
    let j = wait_until(&c, &format!("{url}{path}"), computing).await;
    assert_eq!(j["status"], "running", "the job must still run: {j}");
    assert_eq!(
        j["attempt"], 1,
        "a graceful hand-back gives its attempt back"
    );
    server.crash(); // then a crash
    let (server, url) = start_server(&db, &args, false);
    let done = wait_until(&c, &format!("{url}{path}"), finished).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(
        done["attempt"], 2,
        "the crashed run and the one that finished"
    );
    server.stop();
    let id = path.rsplit('/').next().unwrap();
    assert_eq!(
        counts(&db, id).await,
        (4, 1),
        "four claims, one crash charged"
    );
}

/// Fills the file system of `dir` with one file until writes fail; returns its path.
fn fill(dir: &Path) -> PathBuf {
    let path = dir.join("filler");
    let mut f = std::fs::File::create(&path).unwrap();
    let big = vec![0u8; 1 << 20];
    while f.write_all(&big).is_ok() {}
    let small = vec![0u8; 4096];
    while f.write_all(&small).is_ok() {}
    let _ = f.sync_all();
    path
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_refuses_new_data_with_507_and_loses_no_result() {
    let Some(fs) = Tmpfs::mount(24) else { return };
    let db = fs.dir.join("kincal.db");
    let c = reqwest::Client::new();
    let (server, url) = start_server(&db, &["--lease-secs", "2"], false);
    let (ds, path) = start_long_job(&c, &url, 1000).await;

    let filler = fill(&fs.dir);
    let r = upload(&c, &url, &csv_3d(200, 4)).await;
    assert_eq!(r.status(), 507, "an upload to a full disk");
    let body: Value = r.json().await.unwrap();
    assert!(
        body["error"].as_str().unwrap().contains("disk is full"),
        "{body}"
    );
    let r = submit(&c, &url, &long_job(&ds, 10)).await;
    assert_eq!(r.status(), 507, "a job submitted to a full disk");

    // The job finishes computing; its result cannot be written and is kept, the write retried.
    let health = wait_until(&c, &format!("{url}/healthz"), |h| {
        h["unsaved_results"].as_u64() >= Some(1)
    })
    .await;
    assert_eq!(health["status"], "ok");
    let j = get(&c, &format!("{url}{path}")).await;
    assert_eq!(
        j["status"], "running",
        "not finished while its result is unsaved: {j}"
    );

    // Space returns: the result lands by itself, from the same run.
    std::fs::remove_file(&filler).unwrap();
    let done = wait_until(&c, &format!("{url}{path}"), finished).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    assert_eq!(
        done["attempt"], 1,
        "the result of the first run, not a rerun"
    );
    assert_eq!(done["result"]["starts"], 1000);
    assert_eq!(
        get(&c, &format!("{url}/healthz")).await["unsaved_results"],
        0
    );
    // New data is accepted again, and the refused upload left nothing behind.
    assert_eq!(upload(&c, &url, &csv_3d(200, 4)).await.status(), 201);
    let list = get(&c, &format!("{url}/api/datasets")).await;
    assert_eq!(list.as_array().unwrap().len(), 2, "{list}");
    server.stop();
    let db = kincal::db::connect(&kincal::db::Location::File(db.clone()))
        .await
        .unwrap();
    let ok = kincal::db::integrity_check(&db).await.unwrap();
    assert_eq!(ok.as_deref(), Some("ok"));
    db.close().await;
}

fn chmod(path: &Path, mode: u32) {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_read_only_database_answers_503_and_writes_again_once_writable() {
    // The server runs as `nobody` (root ignores file modes) in a directory it may write.
    let dir = tempfile::tempdir().unwrap();
    chmod(dir.path(), 0o777);
    let db = dir.path().join("kincal.db");
    let c = reqwest::Client::new();
    let (server, url) = start_server(&db, &[], true);
    let csv = csv_3d(40, 5);
    assert_eq!(upload(&c, &url, &csv).await.status(), 201);
    server.stop();

    chmod(&db, 0o444);
    let (server, url) = start_server(&db, &[], true);
    let list = get(&c, &format!("{url}/api/datasets")).await;
    assert_eq!(list.as_array().unwrap().len(), 1, "reads still work");
    let ds = list[0]["id"].as_str().unwrap().to_owned();
    let r = upload(&c, &url, &csv).await;
    assert_eq!(r.status(), 503, "an upload to a read-only database");
    assert_eq!(r.headers()["retry-after"], "5");
    let r = submit(
        &c,
        &url,
        &json!({ "dataset_id": ds, "robot": "HP20D", "model": "dh-" }),
    )
    .await;
    assert_eq!(r.status(), 503, "a job submitted to a read-only database");

    // Writable again (the database and the files SQLite made beside it): service resumes by
    // itself, without a restart.
    for entry in std::fs::read_dir(dir.path()).unwrap() {
        chmod(&entry.unwrap().path(), 0o644);
    }
    let t = Instant::now();
    let status = loop {
        let s = upload(&c, &url, &csv).await.status();
        if s == 201 || t.elapsed() > Duration::from_secs(60) {
            break s;
        }
        tokio::time::sleep(Duration::from_millis(200)).await;
    };
    assert_eq!(status, 201, "uploads work again once the file is writable");
    let r = submit(
        &c,
        &url,
        &json!({ "dataset_id": ds, "robot": "HP20D", "model": "dh-" }),
    )
    .await;
    assert_eq!(r.status(), 202);
    let id = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let done = wait_until(&c, &format!("{url}/api/jobs/{id}"), finished).await;
    assert_eq!(
        done["status"], "succeeded",
        "the worker writes again too: {done}"
    );
    let list = get(&c, &format!("{url}/api/datasets")).await;
    assert_eq!(
        list.as_array().unwrap().len(),
        2,
        "the refused upload stored nothing"
    );
    server.stop();
}
