//! The queue end to end (issue 14), against the release binary: Stage 2 jobs per second with
//! 1 and 2 worker processes behind an API-only node, and the latency of a poll on node B that
//! follows a write on node A, on SQLite (one file) and on PostgreSQL, in one run.
//!
//! `cargo bench --bench scale` (PostgreSQL rows need `KINCAL_TEST_PG`, a server URL such as
//! `scripts/pg.sh start` prints; without it only SQLite is measured). `SCALE_JOBS` sets the
//! jobs per throughput run (default 200).

#[path = "../tests/server/mod.rs"]
mod server;

use serde_json::json;
use server::{
    cancel_seen_across, get, pg_database, stage2_request, start_server, start_worker,
    submit_accepted, upload_datasets,
};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

async fn count(c: &reqwest::Client, url: &str, status: &str) -> usize {
    let v = get(c, &format!("{url}/api/jobs?status={status}&limit=1000")).await;
    v.as_array().map_or(0, |a| a.len())
}

/// A database for one measurement: a new file, or a new PostgreSQL database.
async fn fresh(backend: &str, dir: &Path, k: usize) -> PathBuf {
    match backend {
        "sqlite" => dir.join(format!("bench-{k}.db")),
        _ => PathBuf::from(pg_database().await.expect("a PostgreSQL server")),
    }
}

/// Seconds from starting `workers` worker processes (one job at a time each) to the last of
/// `jobs` queued Stage 2 jobs succeeded.
async fn drain(c: &reqwest::Client, db: &Path, workers: usize, jobs: usize) -> f64 {
    let (api, url) = start_server(db, &["--workers", "0"], false);
    let ds = upload_datasets(c, &url).await;
    for i in 0..jobs {
        submit_accepted(c, &url, &stage2_request(i, &ds)).await;
    }
    let t = Instant::now();
    let procs: Vec<_> = (0..workers)
        .map(|_| start_worker(db, &["--workers", "1"]))
        .collect();
    // Cheap polls (one row each), so that the measuring does not load the database.
    let (queued, running) = (
        format!("{url}/api/jobs?status=queued&limit=1"),
        format!("{url}/api/jobs?status=running&limit=1"),
    );
    while get(c, &queued).await != json!([]) || get(c, &running).await != json!([]) {
        assert!(
            t.elapsed() < Duration::from_secs(600),
            "the queue never drained"
        );
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let secs = t.elapsed().as_secs_f64();
    assert_eq!(count(c, &url, "succeeded").await, jobs);
    for p in procs {
        p.stop();
    }
    api.stop();
    secs
}

/// Milliseconds from node A's answer to a cancel until a poll of node B shows it, per sample.
async fn cross_node(c: &reqwest::Client, db: &Path, samples: usize) -> Vec<f64> {
    let (a, url_a) = start_server(db, &["--workers", "0"], false);
    let (b, url_b) = start_server(db, &["--workers", "0"], false);
    let ds = upload_datasets(c, &url_a).await;
    let mut out = Vec::with_capacity(samples);
    for i in 0..samples {
        let path = submit_accepted(c, &url_a, &stage2_request(i, &ds)).await;
        let (took, seen) = cancel_seen_across(c, &url_a, &url_b, &path).await;
        assert_eq!(seen["status"], "cancelled");
        out.push(took.as_secs_f64() * 1e3);
    }
    a.stop();
    b.stop();
    out
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` runs it with no flag: skip then.
    if !std::env::args().any(|a| a == "--bench") {
        return;
    }
    let jobs: usize = std::env::var("SCALE_JOBS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    let mut backends = vec!["sqlite"];
    if std::env::var_os("KINCAL_TEST_PG").is_some() {
        backends.push("postgres");
    } else {
        eprintln!("no KINCAL_TEST_PG: PostgreSQL is not measured");
    }
    let c = reqwest::Client::new();
    let dir = tempfile::tempdir().unwrap();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "Stage 2 jobs end to end: {jobs} queued jobs (HP20D, DH(-) / DH(-)(-) with the tool, 30-50 points), drained by worker processes of one job each; {cores} cores"
    );
    println!(
        "{:<10} {:>8} {:>9} {:>8} {:>14}",
        "backend", "workers", "seconds", "jobs/s", "vs SQLite, 1"
    );
    let mut base = None;
    let mut k = 0;
    for backend in &backends {
        for workers in [1, 2] {
            k += 1;
            let db = fresh(backend, dir.path(), k).await;
            let secs = drain(&c, &db, workers, jobs).await;
            let rate = jobs as f64 / secs;
            let base = *base.get_or_insert(rate);
            println!(
                "{backend:<10} {workers:>8} {secs:>9.2} {rate:>8.1} {:>13.2}x",
                rate / base
            );
        }
    }
    println!();
    println!(
        "A cancel answered by API node A, then polls of API node B until it shows (B had the job's view cached); 50 samples, ms"
    );
    println!(
        "{:<10} {:>8} {:>8} {:>8}",
        "backend", "median", "p95", "max"
    );
    for backend in &backends {
        k += 1;
        let db = fresh(backend, dir.path(), k).await;
        let mut ms = cross_node(&c, &db, 50).await;
        let (med, p95, max) = (
            quantile(&mut ms, 0.5),
            quantile(&mut ms, 0.95),
            quantile(&mut ms, 1.0),
        );
        println!("{backend:<10} {med:>8.2} {p95:>8.2} {max:>8.2}");
    }
}
