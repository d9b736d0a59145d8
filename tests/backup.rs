//! Backups: `kincal db backup` of a live SQLite database while clients upload and jobs run,
//! then `kincal db restore`: the copy passes `PRAGMA integrity_check` and holds every write
//! acknowledged before the backup started. PostgreSQL: a `pg_dump` restored with `pg_restore`
//! into a new database serves the same data (`KINCAL_TEST_PG`, see tests/scale.rs).

mod server;

use serde_json::Value;
use server::{csv_3d, get, pg_database, start_server, submit_accepted, wait_until};
use std::path::Path;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn kincal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(args)
        .env_remove("KINCAL_DB")
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Uploads datasets until `stop`, pushing each acknowledged (201) id onto `acked`.
async fn uploader(url: String, seed: u64, stop: Arc<AtomicBool>, acked: Arc<Mutex<Vec<String>>>) {
    let c = reqwest::Client::new();
    let mut n = 0;
    while !stop.load(Ordering::Relaxed) {
        let r = server::upload(&c, &url, &csv_3d(12, seed * 10_000 + n)).await;
        n += 1;
        if r.status() == 201 {
            let id = r.json::<Value>().await.unwrap()["id"]
                .as_str()
                .unwrap()
                .to_owned();
            acked.lock().unwrap().push(id);
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_backup_under_write_load_restores_whole_with_every_acknowledged_write() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("kincal.db");
    let (live, url) = start_server(&db, &["--workers", "2"], false);
    let c = reqwest::Client::new();
    let first = server::upload_datasets(&c, &url).await;
    let jobs: Vec<String> = {
        let mut v = Vec::new();
        for i in 0..4 {
            v.push(submit_accepted(&c, &url, &server::stage2_request(i, &first)).await);
        }
        v
    };
    let stop = Arc::new(AtomicBool::new(false));
    let acked = Arc::new(Mutex::new(first.clone()));
    let writers: Vec<_> = (0..3)
        .map(|s| tokio::spawn(uploader(url.clone(), s, stop.clone(), acked.clone())))
        .collect();
    tokio::time::sleep(Duration::from_millis(1500)).await;

    let before: Vec<String> = acked.lock().unwrap().clone();
    let backup = dir.path().join("backup.db");
    let (db_s, bak_s) = (
        db.to_str().unwrap().to_owned(),
        backup.to_str().unwrap().to_owned(),
    );
    let t = Instant::now();
    let out = tokio::task::spawn_blocking(move || {
        kincal(&["db", "backup", "--db", &db_s, "--to", &bak_s])
    })
    .await
    .unwrap();
    let took = t.elapsed();
    assert!(out.status.success(), "{}", stderr(&out));
    tokio::time::sleep(Duration::from_millis(500)).await;
    stop.store(true, Ordering::Relaxed);
    for w in writers {
        w.await.unwrap();
    }
    let total = acked.lock().unwrap().len();
    let bytes = std::fs::metadata(&backup).unwrap().len();
    eprintln!(
        "backup: {bytes} bytes in {took:?}; {} uploads acknowledged before it, {total} in all",
        before.len()
    );
    assert!(total > before.len(), "the writes went on during the backup");

    // A database the running server holds is never replaced.
    let refused = kincal(&[
        "db",
        "restore",
        "--from",
        &bak(&backup),
        "--to",
        &bak(&db),
        "--force",
    ]);
    assert!(!refused.status.success());
    assert!(
        stderr(&refused).contains("has the database open"),
        "{}",
        stderr(&refused)
    );
    let done = wait_jobs(&c, &url, &jobs).await;
    live.stop();

    let restored = dir.path().join("restored.db");
    let out = kincal(&[
        "db",
        "restore",
        "--from",
        &bak(&backup),
        "--to",
        &bak(&restored),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let again = kincal(&[
        "db",
        "restore",
        "--from",
        &bak(&backup),
        "--to",
        &bak(&restored),
    ]);
    assert!(!again.status.success());
    assert!(stderr(&again).contains("--force"), "{}", stderr(&again));
    let forced = kincal(&[
        "db",
        "restore",
        "--from",
        &bak(&backup),
        "--to",
        &bak(&restored),
        "--force",
    ]);
    assert!(forced.status.success(), "{}", stderr(&forced));

    assert_eq!(integrity(&restored).await.as_deref(), Some("ok"));
    let (restored_server, url) = start_server(&restored, &["--workers", "0"], false);
    for id in &before {
        let r = c
            .get(format!("{url}/api/datasets/{id}"))
            .send()
            .await
            .unwrap();
        assert_eq!(
            r.status(),
            200,
            "dataset {id}, acknowledged before the backup"
        );
    }
    // The jobs were queued before the backup: each is there, finished or back in the queue.
    for (path, _) in &done {
        let j = get(&c, &format!("{url}{path}")).await;
        assert!(j["status"].is_string(), "{path}: {j}");
    }
    restored_server.stop();
}

fn bak(p: &Path) -> String {
    p.to_str().unwrap().to_owned()
}

/// `PRAGMA integrity_check` of a SQLite file, through `db::` ("ok" when it is sound).
async fn integrity(path: &Path) -> Option<String> {
    let db = kincal::db::connect(&kincal::db::Location::File(path.to_owned()))
        .await
        .unwrap();
    let report = kincal::db::integrity_check(&db).await.unwrap();
    db.close().await;
    report
}

/// Waits for every job to finish; each one's path and final view.
async fn wait_jobs(c: &reqwest::Client, url: &str, jobs: &[String]) -> Vec<(String, Value)> {
    let mut done = Vec::new();
    for path in jobs {
        let v = wait_until(c, &format!("{url}{path}"), server::finished).await;
        done.push((path.clone(), v));
    }
    done
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_pg_dump_restored_into_a_new_database_serves_the_same_data() {
    let Some(pg) = pg_database().await else {
        return;
    };
    let c = reqwest::Client::new();
    let (live, url) = start_server(Path::new(&pg), &[], false);
    let datasets = server::upload_datasets(&c, &url).await;
    let job = submit_accepted(&c, &url, &server::stage2_request(0, &datasets)).await;
    let finished = wait_until(&c, &format!("{url}{job}"), server::finished).await;
    assert_eq!(finished["status"], "succeeded", "{finished}");
    live.stop();

    let dir = tempfile::tempdir().unwrap();
    let dump = dir.path().join("kincal.dump");
    let out = Command::new("pg_dump")
        .args(["--format=custom", "--file"])
        .arg(&dump)
        .arg(&pg)
        .output()
        .expect("pg_dump (Debian's postgresql-client) is installed");
    assert!(out.status.success(), "pg_dump: {}", stderr(&out));
    let target = server::create_pg_database(&std::env::var("KINCAL_TEST_PG").unwrap()).await;
    let out = Command::new("pg_restore")
        .args(["--no-owner", "--exit-on-error", "--dbname", &target])
        .arg(&dump)
        .output()
        .unwrap();
    assert!(out.status.success(), "pg_restore: {}", stderr(&out));

    let (restored, url) = start_server(Path::new(&target), &["--workers", "0"], false);
    for id in &datasets {
        let r = c
            .get(format!("{url}/api/datasets/{id}"))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "dataset {id}");
    }
    let back = get(&c, &format!("{url}{job}")).await;
    assert_eq!(back, finished, "the job and its result, as before the dump");
    restored.stop();
}
