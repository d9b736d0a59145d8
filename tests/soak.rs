//! A soak test of the built binary, bounded in time: an hour of mixed load compressed into
//! `KINCAL_SOAK_SECS` (default 300; scripts/test runs the full length). Several users at once
//! upload, submit, cancel, poll, list and send bad requests; the server is restarted in the
//! middle. At the end every acknowledged write is in the database, the server's RSS stayed flat
//! within each of its two runs, and the audit log's bytes per request are bounded.

mod server;

use serde_json::{Value, json};
use server::{Server, csv_3d, start_server};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant};

const USERS: usize = 4;

/// What the clients saw acknowledged, and how many requests they sent.
#[derive(Default)]
struct Ledger {
    datasets: Mutex<Vec<String>>,
    jobs: Mutex<Vec<String>>,
    requests: AtomicU64,
}

struct Shared {
    url: RwLock<String>,
    stop: AtomicBool,
    ledger: Ledger,
}

fn add_user(db: &Path, name: &str, role: &str) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(["users", "add", name, "--role", role, "--db"])
        .arg(db)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .last()
        .unwrap()
        .to_owned()
}

/// The server's resident set, in kB (Linux).
fn rss_kb(pid: u32) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Uploads a dataset; its id when acknowledged.
async fn upload(
    c: &reqwest::Client,
    url: &str,
    token: &str,
    name: &str,
    seed: u64,
) -> Option<String> {
    let rb = c
        .post(format!("{url}/api/datasets?name={name}"))
        .bearer_auth(token);
    let r = rb
        .header("content-type", "text/csv")
        .body(csv_3d(24, seed))
        .send()
        .await
        .ok()?;
    if r.status() != 201 {
        return None;
    }
    Some(r.json::<Value>().await.ok()?["id"].as_str()?.to_owned())
}

/// Submits a Stage 2 job; its id when acknowledged.
async fn submit(
    c: &reqwest::Client,
    url: &str,
    token: &str,
    ds: &str,
    seed: u64,
) -> Option<String> {
    let body = json!({"dataset_id": ds, "robot": "HP20D", "model": "dh-", "seed": seed});
    let r = c
        .post(format!("{url}/api/jobs"))
        .bearer_auth(token)
        .json(&body)
        .send()
        .await
        .ok()?;
    if r.status() != 202 {
        return None;
    }
    Some(r.json::<Value>().await.ok()?["id"].as_str()?.to_owned())
}

/// One user's loop: a mix of writes, reads and bad requests until `stop`.
async fn user(shared: Arc<Shared>, token: String, n: u64) {
    let c = reqwest::Client::builder()
        .timeout(Duration::from_secs(30))
        .build()
        .unwrap();
    let (mut mine, mut jobs): (Vec<String>, Vec<String>) = (Vec::new(), Vec::new());
    let mut i = 0u64;
    while !shared.stop.load(Ordering::Relaxed) {
        i += 1;
        let url = shared.url.read().unwrap().clone();
        shared.ledger.requests.fetch_add(1, Ordering::Relaxed);
        let rb = match i % 10 {
            0 | 5 => {
                if let Some(id) =
                    upload(&c, &url, &token, &format!("soak-{n}-{i}"), n << 32 | i).await
                {
                    shared.ledger.datasets.lock().unwrap().push(id.clone());
                    mine.push(id);
                }
                continue;
            }
            1 if !mine.is_empty() => {
                let ds = &mine[(i as usize) % mine.len()];
                if let Some(id) = submit(&c, &url, &token, ds, i).await {
                    shared.ledger.jobs.lock().unwrap().push(id.clone());
                    jobs.push(id);
                }
                continue;
            }
            2 if !jobs.is_empty() => {
                let id = &jobs[(i as usize / 10) % jobs.len()];
                c.post(format!("{url}/api/jobs/{id}/cancel"))
                    .bearer_auth(&token)
            }
            3 | 7 if !jobs.is_empty() => {
                let id = jobs.last().unwrap();
                c.get(format!("{url}/api/jobs/{id}")).bearer_auth(&token)
            }
            4 => c
                .get(format!("{url}/api/jobs?limit=20"))
                .bearer_auth(&token),
            6 => {
                // A malformed upload (422).
                let rb = c
                    .post(format!("{url}/api/datasets?name=bad"))
                    .bearer_auth(&token);
                rb.header("content-type", "text/csv").body("q1,x\n1,2,3\n")
            }
            8 => {
                let rb = c.post(format!("{url}/api/jobs")).bearer_auth(&token);
                rb.header("content-type", "application/json").body("{nope")
            }
            // No token, and a long path: refused, and bounded in the audit log.
            9 => c.post(format!("{url}/api/{}", "a".repeat(4000))),
            _ => c.get(format!("{url}/api/datasets")).bearer_auth(&token),
        };
        if let Ok(r) = rb.send().await {
            let _ = r.bytes().await;
        }
        tokio::time::sleep(Duration::from_millis(40)).await;
    }
}

/// Samples the RSS of the server whose pid is in `pid` every 500 ms into `samples`
/// (tagged by run) until `stop`.
async fn sampler(
    shared: Arc<Shared>,
    pid: Arc<Mutex<(u32, usize)>>,
    samples: Arc<Mutex<Vec<(usize, u64)>>>,
) {
    while !shared.stop.load(Ordering::Relaxed) {
        let (p, run) = *pid.lock().unwrap();
        if let Some(kb) = rss_kb(p) {
            samples.lock().unwrap().push((run, kb));
        }
        tokio::time::sleep(Duration::from_millis(500)).await;
    }
}

fn median(mut v: Vec<u64>) -> u64 {
    v.sort_unstable();
    v[v.len() / 2]
}

/// The RSS of one run stayed flat: after a warm-up fifth, the median of the last third is
/// within 1.5 times that of the first third (a leak of the load's size grows it far more).
fn assert_flat(run: usize, kb: &[u64]) {
    let steady = &kb[kb.len() / 5..];
    let third = steady.len() / 3;
    assert!(third >= 3, "run {run}: too few RSS samples ({})", kb.len());
    let first = median(steady[..third].to_vec());
    let last = median(steady[steady.len() - third..].to_vec());
    let max = kb.iter().max().unwrap();
    eprintln!("soak: run {run} RSS first third {first} kB, last third {last} kB, max {max} kB");
    assert!(
        last * 2 <= first * 3,
        "run {run}: RSS grew from {first} kB to {last} kB"
    );
}

fn start(db: &Path) -> (Server, String) {
    start_server(db, &["--workers", "2"], false)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_hour_of_mixed_load_with_a_restart_loses_nothing_and_stays_flat() {
    let secs: u64 = std::env::var("KINCAL_SOAK_SECS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(300);
    let dir = tempfile::tempdir().unwrap();
    let db: PathBuf = dir.path().join("kincal.db");
    let admin = add_user(&db, "root", "admin");
    let tokens: Vec<String> = (0..USERS)
        .map(|i| add_user(&db, &format!("op{i}"), "operator"))
        .collect();
    let (srv, url) = start(&db);
    let shared = Arc::new(Shared {
        url: RwLock::new(url),
        stop: AtomicBool::new(false),
        ledger: Ledger::default(),
    });
    let pid = Arc::new(Mutex::new((srv.0.id(), 0usize)));
    let samples = Arc::new(Mutex::new(Vec::new()));
    let mut tasks: Vec<_> = tokens
        .iter()
        .enumerate()
        .map(|(n, t)| tokio::spawn(user(shared.clone(), t.clone(), n as u64)))
        .collect();
    tasks.push(tokio::spawn(sampler(
        shared.clone(),
        pid.clone(),
        samples.clone(),
    )));
    let t = tokio::time::Instant::now();
    tokio::time::sleep(Duration::from_secs(secs / 2)).await;
    // The restart: SIGTERM (in-flight jobs go back to the queue), then a new process.
    tokio::task::spawn_blocking(move || srv.stop())
        .await
        .unwrap();
    let (srv, url) = start(&db);
    *shared.url.write().unwrap() = url.clone();
    *pid.lock().unwrap() = (srv.0.id(), 1);
    tokio::time::sleep_until(t + Duration::from_secs(secs)).await;
    shared.stop.store(true, Ordering::Relaxed);
    for task in tasks {
        task.await.unwrap();
    }
    check_writes(&shared.ledger, &url, &admin).await;
    srv.stop();
    let samples = samples.lock().unwrap().clone();
    for run in 0..2 {
        let kb: Vec<u64> = samples.iter().filter(|s| s.0 == run).map(|s| s.1).collect();
        assert_flat(run, &kb);
    }
    check_audit(&db, shared.ledger.requests.load(Ordering::Relaxed)).await;
}

/// Every acknowledged dataset and job is there; every job ends.
async fn check_writes(ledger: &Ledger, url: &str, admin: &str) {
    let c = reqwest::Client::new();
    let datasets = ledger.datasets.lock().unwrap().clone();
    let jobs = ledger.jobs.lock().unwrap().clone();
    eprintln!(
        "soak: {} datasets and {} jobs acknowledged",
        datasets.len(),
        jobs.len()
    );
    assert!(datasets.len() > 10 && jobs.len() > 10, "the load ran");
    for id in &datasets {
        let r = c
            .get(format!("{url}/api/datasets/{id}"))
            .bearer_auth(admin)
            .send()
            .await
            .unwrap();
        assert_eq!(r.status(), 200, "acknowledged dataset {id}");
    }
    let mut states = std::collections::BTreeMap::<String, usize>::new();
    let drain = Instant::now();
    for id in &jobs {
        let view = loop {
            assert!(
                drain.elapsed() < Duration::from_secs(600),
                "job {id} never ended"
            );
            let r = c
                .get(format!("{url}/api/jobs/{id}"))
                .bearer_auth(admin)
                .send()
                .await
                .unwrap();
            assert_eq!(r.status(), 200, "acknowledged job {id}");
            let v: Value = r.json().await.unwrap();
            if !server::finished(&v) {
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
            break v;
        };
        *states
            .entry(view["status"].as_str().unwrap().to_owned())
            .or_default() += 1;
    }
    eprintln!("soak: jobs by final state {states:?}");
    assert!(!states.contains_key("failed"), "no job failed: {states:?}");
}

/// The audit log's bytes (its text) per request sent stay small: refused requests are
/// recorded bounded, reads not at all.
async fn check_audit(db: &Path, requests: u64) {
    let pool = kincal::db::connect(&kincal::db::Location::File(db.to_owned()))
        .await
        .unwrap();
    let entries = kincal::db::audit::list(&pool, &kincal::db::audit::Filter::default(), 10_000_000)
        .await
        .unwrap();
    pool.close().await;
    let sizes: Vec<usize> = entries
        .iter()
        .map(|e| serde_json::to_string(e).unwrap().len())
        .collect();
    let bytes: usize = sizes.iter().sum();
    let largest = sizes.iter().max().copied().unwrap_or(0);
    // The unauthenticated 4,000-character paths are cut, not stored whole.
    assert!(largest < 4000, "an audit entry of {largest} bytes");
    let per_request = bytes as f64 / requests as f64;
    eprintln!(
        "soak: {requests} requests, {} audit entries, {bytes} bytes ({per_request:.0} bytes/request, largest {largest})",
        entries.len()
    );
    assert!(per_request < 400.0, "{per_request} audit bytes per request");
}
