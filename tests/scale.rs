//! Scale-out on PostgreSQL (issue 14), against the release binary: two API nodes and two worker
//! processes on one database with a worker killed mid-run, a poll on one node after a write on
//! another, and `kincal db copy` from a SQLite file. They need a PostgreSQL server
//! (`KINCAL_TEST_PG`; scripts/test starts one, and with `KINCAL_REQUIRE_PG=1` its absence fails).

mod server;

use serde_json::{Value, json};
use server::{
    cancel_seen_across, csv_3d, finished, get, pg_database, stage2_request, start_server,
    start_worker, submit, submit_accepted, upload, upload_datasets, wait_until,
};
use std::path::Path;
use std::time::{Duration, Instant};

/// Submits jobs `0..n`, job `i` through API node `i % urls.len()`, two per node at a time (a
/// node checks a request on its bounded compute slots, and answers 503 with Retry-After when
/// they are taken, which is honoured here); returns each job's URL on the node that took it.
async fn submit_all(
    c: &reqwest::Client,
    urls: &[String],
    datasets: &[String],
    n: usize,
) -> Vec<String> {
    let mut out = Vec::with_capacity(n);
    for chunk in (0..n).collect::<Vec<_>>().chunks(2 * urls.len()) {
        let sent = chunk.iter().map(|&i| {
            let url = &urls[i % urls.len()];
            let body = stage2_request(i, datasets);
            async move { format!("{url}{}", submit_accepted(c, url, &body).await) }
        });
        out.extend(futures::future::join_all(sent).await);
    }
    out
}

/// A result without what differs from run to run by design (its wall-clock time).
fn comparable(mut v: Value) -> Value {
    fn strip(v: &mut Value) {
        match v {
            Value::Object(m) => {
                m.remove("elapsed_ms");
                m.values_mut().for_each(strip);
            }
            Value::Array(a) => a.iter_mut().for_each(strip),
            _ => {}
        }
    }
    strip(&mut v);
    v
}

/// How many jobs have succeeded, from one node's listing (paged by its `next-cursor`).
async fn succeeded(c: &reqwest::Client, url: &str) -> usize {
    let mut n = 0;
    let mut cursor: Option<String> = None;
    loop {
        let mut page = format!("{url}/api/jobs?status=succeeded&limit=1000");
        if let Some(k) = &cursor {
            page += &format!("&cursor={k}");
        }
        let r = c.get(&page).send().await.unwrap();
        cursor = r
            .headers()
            .get("next-cursor")
            .and_then(|v| v.to_str().ok())
            .map(str::to_owned);
        let rows: Value = r.json().await.unwrap();
        n += rows.as_array().map_or(0, |a| a.len());
        if cursor.is_none() {
            return n;
        }
    }
}

const JOBS: usize = 300;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_hundred_jobs_on_two_api_nodes_and_two_workers_one_killed_succeed_once_as_on_sqlite()
{
    let Some(pg) = pg_database().await else {
        return;
    };
    let c = reqwest::Client::new();
    let db = Path::new(&pg);
    let node = ["--workers", "0", "--lease-secs", "1"];
    let (api_a, url_a) = start_server(db, &node, false);
    let (api_b, url_b) = start_server(db, &node, false);
    let urls = [url_a.clone(), url_b.clone()];
    let datasets = upload_datasets(&c, &url_a).await;
    // All queued first, so that the kill lands with most of the queue still to run.
    let jobs = submit_all(&c, &urls, &datasets, JOBS).await;
    let lease = ["--workers", "2", "--lease-secs", "1"];
    let doomed = start_worker(db, &lease);
    let survivor = start_worker(db, &lease);

    // Kill one worker mid-run: once a tenth of the jobs are done, while it holds a job.
    let t = Instant::now();
    let mut done = succeeded(&c, &url_b).await;
    while done < JOBS / 10 {
        assert!(
            t.elapsed() < Duration::from_secs(300),
            "only {done} jobs done"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
        done = succeeded(&c, &url_b).await;
    }
    // Frozen first (SIGSTOP), so that what it holds can be read and cannot change; the kill
    // comes once it holds a job (it may be between two jobs: then it runs on a moment).
    // A lease only ends 1 s after its last heartbeat, so nothing is recovered meanwhile.
    let pool = kincal::db::connect(&pg.parse().unwrap()).await.unwrap();
    let pid = doomed.0.id();
    let signal = |sig: &str| {
        let ok = std::process::Command::new("kill")
            .args([sig, &pid.to_string()])
            .status()
            .unwrap()
            .success();
        assert!(ok, "kill {sig} {pid}");
    };
    let held: Vec<String> = loop {
        signal("-STOP");
        // A statement it sent before it froze (a claim, a result) still lands: let it, well
        // within the 1-s lease, before reading.
        tokio::time::sleep(Duration::from_millis(100)).await;
        let held = kincal::db::jobs::running_in_process(&pool, pid)
            .await
            .unwrap();
        if !held.is_empty() {
            break held;
        }
        signal("-CONT");
        tokio::time::sleep(Duration::from_millis(2)).await;
    };
    doomed.crash();
    let killed_at = succeeded(&c, &url_b).await;
    assert!(killed_at < JOBS, "the kill came too late: {killed_at} done");

    let mut views = Vec::new();
    for (i, job) in jobs.iter().enumerate() {
        // Polled on the other node than the one that took it.
        let other = job.replace(&urls[i % 2], &urls[(i + 1) % 2]);
        views.push(wait_until(&c, &other, finished).await);
    }
    // The jobs the killed worker held (it ran two at a time) ran again, and no other did.
    assert!((1..=2).contains(&held.len()), "{held:?}");
    for (i, v) in views.iter().enumerate() {
        assert_eq!(v["status"], "succeeded", "job {i}: {v}");
        let again = held.iter().any(|h| v["id"] == h.as_str());
        assert_eq!(
            v["attempt"].as_i64(),
            Some(if again { 2 } else { 1 }),
            "job {i} (held by the killed worker: {again}): {v}"
        );
    }
    let rerun = held.len();
    // Exactly once: each job was claimed once per attempt (no claim was lost or doubled), and
    // its one result was written by the claim that held it.
    let t = kincal::db::jobs::tally(&pool).await.unwrap();
    assert_eq!(
        (t.claims, t.attempts, t.results),
        ((JOBS + rerun) as i64, (JOBS + rerun) as i64, JOBS as i64)
    );
    pool.close().await;
    survivor.stop();
    api_a.stop();
    api_b.stop();
    eprintln!("{JOBS} jobs on PostgreSQL: worker killed after {killed_at} done, {rerun} ran again");

    // The same jobs on one SQLite node give the same results, bit for bit.
    let dir = tempfile::tempdir().unwrap();
    let (sqlite, url) = start_server(&dir.path().join("kincal.db"), &["--workers", "2"], false);
    let datasets = upload_datasets(&c, &url).await;
    let jobs = submit_all(&c, std::slice::from_ref(&url), &datasets, JOBS).await;
    for (i, job) in jobs.iter().enumerate() {
        let v = wait_until(&c, job, finished).await;
        assert_eq!(v["status"], "succeeded", "SQLite job {i}: {v}");
        assert_eq!(
            comparable(v["result"].clone()),
            comparable(views[i]["result"].clone()),
            "job {i}: PostgreSQL and SQLite results differ"
        );
    }
    sqlite.stop();
}

/// A write answered by node A (a cancel) shows in a poll of node B at once: B's cached view of
/// the job is retired by the NOTIFY, not by its 50-ms lifetime.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_poll_on_one_node_sees_a_write_on_another() {
    let Some(pg) = pg_database().await else {
        return;
    };
    let c = reqwest::Client::new();
    let db = Path::new(&pg);
    let (api_a, url_a) = start_server(db, &["--workers", "0"], false);
    let (api_b, url_b) = start_server(db, &["--workers", "0"], false);
    let datasets = upload_datasets(&c, &url_a).await;
    let mut worst = Duration::ZERO;
    for i in 0..20 {
        let r = submit(&c, &url_a, &stage2_request(i, &datasets)).await;
        assert_eq!(r.status(), 202);
        let path = r.headers()["location"].to_str().unwrap().to_owned();
        let (took, seen) = cancel_seen_across(&c, &url_a, &url_b, &path).await;
        worst = worst.max(took);
        assert_eq!(seen["status"], "cancelled");
    }
    eprintln!("a cancel on node A seen on node B within {worst:?} (worst of 20)");
    // Generous, on a loaded 2-core machine. Without NOTIFY the
    // bound is the view cache's 50 ms lifetime, which this does not tell apart; the benchmark
    // (benches/scale.rs) measures the latency itself.
    assert!(worst < Duration::from_secs(2), "{worst:?}");
    api_a.stop();
    api_b.stop();
}

/// An idle worker claims a job submitted on an API node at once: the NOTIFY wakes it, where its
/// idle poll on PostgreSQL comes only every 10 s.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_worker_is_woken_by_a_submit_on_another_node() {
    let Some(pg) = pg_database().await else {
        return;
    };
    let c = reqwest::Client::new();
    let db = Path::new(&pg);
    let (api, url) = start_server(db, &["--workers", "0"], false);
    let datasets = upload_datasets(&c, &url).await;
    let worker = start_worker(db, &["--workers", "1"]);
    // Past its first look at the (empty) queue: it sleeps now.
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let mut worst = Duration::ZERO;
    for i in 0..5 {
        let t = Instant::now();
        let r = submit(&c, &url, &stage2_request(i, &datasets)).await;
        assert_eq!(r.status(), 202);
        let job = format!("{url}{}", r.headers()["location"].to_str().unwrap());
        let done = wait_until(&c, &job, finished).await;
        assert_eq!(done["status"], "succeeded");
        worst = worst.max(t.elapsed());
        tokio::time::sleep(Duration::from_millis(300)).await;
    }
    eprintln!("submitted to succeeded, with an idle worker: {worst:?} at worst of 5");
    assert!(
        worst < Duration::from_secs(5),
        "the worker waited for its poll: {worst:?}"
    );
    worker.stop();
    api.stop();
}

/// A cancel sent to an API node stops a job running in a worker process at once: the NOTIFY
/// reaches the worker, where on SQLite it waits for the job's next heartbeat (a third of the
/// lease: 10 s with the default 30-s lease used here).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancel_through_an_api_node_stops_a_job_in_a_worker_at_once() {
    let Some(pg) = pg_database().await else {
        return;
    };
    let c = reqwest::Client::new();
    let db = Path::new(&pg);
    let (api, url) = start_server(db, &["--workers", "0"], false);
    let r = upload(&c, &url, &csv_3d(60, 3)).await;
    let ds = r.json::<Value>().await.unwrap()["id"]
        .as_str()
        .unwrap()
        .to_owned();
    let worker = start_worker(db, &["--workers", "1"]);
    let long = json!({ "dataset_id": ds, "robot": "HP20D", "model": "dh-", "stage": "assess",
                       "starts": 1000, "seed": 1 });
    let r = submit(&c, &url, &long).await;
    assert_eq!(r.status(), 202);
    let job = format!("{url}{}", r.headers()["location"].to_str().unwrap());
    let running = wait_until(&c, &job, |j| {
        finished(j) || (j["status"] == "running" && j["progress"].as_f64() > Some(0.0))
    })
    .await;
    assert_eq!(running["status"], "running", "{running}");
    let t = Instant::now();
    let r = c.post(format!("{job}/cancel")).send().await.unwrap();
    assert_eq!(r.status(), 200);
    let done = wait_until(&c, &job, finished).await;
    let took = t.elapsed();
    assert_eq!(done["status"], "cancelled", "{done}");
    eprintln!("cancelled through the API node, stopped in the worker process after {took:?}");
    assert!(
        took < Duration::from_secs(5),
        "the cancel waited for a heartbeat: {took:?}"
    );
    worker.stop();
    api.stop();
}

/// `kincal db copy` moves a SQLite service to PostgreSQL: every dataset, job (with its result),
/// robot, account and audit entry, with the same public ids, and new rows get new ids.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn db_copy_moves_a_sqlite_service_to_postgresql_unchanged() {
    let Some(pg) = pg_database().await else {
        return;
    };
    let c = reqwest::Client::new();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("kincal.db");
    let (sqlite, url) = start_server(&file, &["--workers", "1"], false);
    let datasets = upload_datasets(&c, &url).await;
    let jobs = submit_all(&c, std::slice::from_ref(&url), &datasets, 6).await;
    for job in &jobs {
        assert_eq!(wait_until(&c, job, finished).await["status"], "succeeded");
    }
    // The newest job (internal id 6) is deleted: that id is not handed out again after the move.
    let sqlite_db = kincal::db::connect(&kincal::db::Location::File(file.clone()))
        .await
        .unwrap();
    let newest = kincal::db::jobs::get(&sqlite_db, 6)
        .await
        .unwrap()
        .unwrap()
        .uid;
    sqlite_db.close().await;
    let newest = jobs.iter().position(|j| j.ends_with(&newest)).unwrap();
    let r = c.delete(&jobs[newest]).send().await.unwrap();
    assert_eq!(r.status(), 204);
    let jobs: Vec<String> = jobs
        .iter()
        .enumerate()
        .filter(|&(k, _)| k != newest)
        .map(|(_, j)| j.clone())
        .collect();
    let robot = json!({ "name": "cell-7", "joints": [
        {"d": 400, "a": 150, "alpha": -90, "theta": 0},
        {"d": 0, "a": 610, "alpha": 0, "theta": -90},
        {"d": 0, "a": 200, "alpha": -90, "theta": 0},
        {"d": 640, "a": 0, "alpha": 90, "theta": 0},
        {"d": 0, "a": 0, "alpha": -90, "theta": 0},
        {"d": 100, "a": 0, "alpha": 0, "theta": 0}]});
    let r = c
        .post(format!("{url}/api/robots"))
        .json(&robot)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201, "{}", r.text().await.unwrap());
    let lists = ["/api/datasets", "/api/jobs", "/api/robots"];
    let mut before = Vec::new();
    for l in lists {
        before.push(get(&c, &format!("{url}{l}")).await);
    }
    let results: Vec<Value> = futures::future::join_all(jobs.iter().map(|j| get(&c, j))).await;
    sqlite.stop();
    let users = std::process::Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(["users", "add", "olga", "--role", "operator", "--db"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(users.status.success());
    let token = String::from_utf8(users.stdout)
        .unwrap()
        .trim()
        .lines()
        .last()
        .unwrap()
        .to_owned();

    let out = std::process::Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(["db", "copy", "--from"])
        .arg(&file)
        .args(["--to", &pg])
        .output()
        .unwrap();
    let printed = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{printed}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for (table, n) in [("datasets", 3), ("jobs", 5), ("robots", 1), ("users", 1)] {
        assert!(
            printed.lines().any(
                |l| l.split_whitespace().collect::<Vec<_>>() == [table, &n.to_string(), "rows"]
            ),
            "{table}: {n} rows in\n{printed}"
        );
    }
    // A second copy into the same database is refused.
    let again = std::process::Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(["db", "copy", "--from"])
        .arg(&file)
        .args(["--to", &pg])
        .output()
        .unwrap();
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("already holds"));

    let (server, url) = start_server(Path::new(&pg), &["--workers", "1"], false);
    let authed = |path: &str| c.get(format!("{url}{path}")).bearer_auth(&token);
    for (l, want) in lists.iter().zip(&before) {
        let got: Value = authed(l).send().await.unwrap().json().await.unwrap();
        assert_eq!(&got, want, "{l} after the move");
    }
    for (j, want) in jobs.iter().zip(&results) {
        let path = &j[j.find("/api/").unwrap()..];
        let got: Value = authed(path).send().await.unwrap().json().await.unwrap();
        assert_eq!(&got, want, "{path} after the move");
    }
    // The audit log came along (the robot's creation), and new jobs get new internal ids.
    let r = c
        .post(format!("{url}/api/jobs"))
        .bearer_auth(&token)
        .json(&stage2_request(0, &datasets))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 202);
    let pool = kincal::db::connect(&pg.parse().unwrap()).await.unwrap();
    let mut ids: Vec<i64> = kincal::db::jobs::list(&pool, None, 100)
        .await
        .unwrap()
        .iter()
        .map(|j| j.id)
        .collect();
    ids.sort();
    assert_eq!(
        ids,
        vec![1, 2, 3, 4, 5, 7],
        "job 6 was deleted before the move: its id is not reused"
    );
    let robot_created = kincal::db::audit::Filter {
        action: Some("robot.create".into()),
        ..Default::default()
    };
    let entries = kincal::db::audit::list(&pool, &robot_created, 100)
        .await
        .unwrap();
    assert_eq!(entries.len(), 1);
    pool.close().await;
    server.stop();
}
