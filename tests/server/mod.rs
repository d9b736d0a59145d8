//! The release binary as a process, for the tests that kill and restart it (crash.rs,
//! faults.rs): start and stop `kincal serve`, a simulated CSV, polling.
#![allow(dead_code)]

use serde_json::{Value, json};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Kills the server if the test fails half-way, so no orphan keeps computing.
pub struct Server(pub Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Server {
    /// SIGTERM, and the server must exit cleanly.
    pub fn stop(mut self) {
        let pid = self.0.id().to_string();
        Command::new("kill").args(["-TERM", &pid]).status().unwrap();
        assert!(self.0.wait().unwrap().success(), "SIGTERM stops cleanly");
    }

    /// SIGKILL: a crash.
    pub fn crash(mut self) {
        self.0.kill().unwrap();
        self.0.wait().unwrap();
    }
}

pub fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
}

/// Starts `kincal serve` on `db` with `args`; as user `nobody` when `unprivileged` and this runs
/// as root (root ignores file permissions). Returns the process and its base URL.
#[allow(clippy::zombie_processes)]
pub fn start_server(db: &Path, args: &[&str], unprivileged: bool) -> (Server, String) {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_kincal"));
    cmd.args(["serve", "--addr", "127.0.0.1:0"]);
    if !args.contains(&"--workers") {
        cmd.args(["--workers", "1"]);
    }
    cmd.arg("--db")
        .arg(db)
        .args(args)
        .env_remove("KINCAL_TOKEN")
        .stdout(Stdio::piped())
        .stderr(if std::env::var_os("CRASH_TEST_LOG").is_some() {
            Stdio::inherit()
        } else {
            Stdio::null()
        });
    if unprivileged && is_root() {
        use std::os::unix::process::CommandExt;
        cmd.uid(65534).gid(65534);
    }
    let mut child = cmd.spawn().expect("server starts");
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    loop {
        line.clear();
        if out.read_line(&mut line).unwrap() == 0 {
            let status = child.wait().unwrap();
            panic!("server exited before listening: {status}");
        }
        if let Some(at) = line.find("listening on ") {
            let url = line[at + "listening on ".len()..].trim().to_owned();
            std::thread::spawn(move || std::io::copy(&mut out, &mut std::io::sink()));
            return (Server(child), url);
        }
    }
}

/// Starts `kincal worker` on `db` with `args` (no HTTP); returns once it runs.
#[allow(clippy::zombie_processes)]
pub fn start_worker(db: &Path, args: &[&str]) -> Server {
    let mut child = Command::new(env!("CARGO_BIN_EXE_kincal"))
        .arg("worker")
        .arg("--db")
        .arg(db)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(if std::env::var_os("CRASH_TEST_LOG").is_some() {
            Stdio::inherit()
        } else {
            Stdio::null()
        })
        .spawn()
        .expect("worker starts");
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    if out.read_line(&mut line).unwrap() == 0 || !line.starts_with("worker running") {
        let status = child.wait().unwrap();
        panic!("the worker exited before running: {status} {line}");
    }
    std::thread::spawn(move || std::io::copy(&mut out, &mut std::io::sink()));
    Server(child)
}

pub fn csv_3d(rows: usize, seed: u64) -> String {
    use rand::{Rng, SeedableRng};
    let robot = kincal::calib::robots::find_preset("HP20D").unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut s = String::from("q1,q2,q3,q4,q5,q6,x,y,z\n");
    for _ in 0..rows {
        let q: Vec<f64> = (0..6).map(|_| rng.gen_range(-60.0..60.0)).collect();
        let rad: Vec<f64> = q.iter().map(|v: &f64| v.to_radians()).collect();
        let p = kincal::calib::kinematics::tool_point(&robot.geometry(), &rad);
        let qs: Vec<String> = q.iter().map(|v| format!("{v:.4}")).collect();
        s += &format!("{},{:.4},{:.4},{:.4}\n", qs.join(","), p.x, p.y, p.z);
    }
    s
}

pub async fn get(c: &reqwest::Client, url: &str) -> Value {
    c.get(url).send().await.unwrap().json().await.unwrap()
}

pub async fn wait_until(c: &reqwest::Client, url: &str, done: impl Fn(&Value) -> bool) -> Value {
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(600) {
        let v = get(c, url).await;
        if done(&v) {
            return v;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("{url} never reached the expected state");
}

pub async fn upload(c: &reqwest::Client, url: &str, csv: &str) -> reqwest::Response {
    c.post(format!("{url}/api/datasets?name=cell"))
        .header("content-type", "text/csv")
        .body(csv.to_owned())
        .send()
        .await
        .unwrap()
}

pub async fn submit(c: &reqwest::Client, url: &str, body: &Value) -> reqwest::Response {
    c.post(format!("{url}/api/jobs"))
        .json(body)
        .send()
        .await
        .unwrap()
}

/// Job `i` of a run: Stage 2 over three datasets, two models, with and without the tool, by
/// trust region and LM (24 kinds, so results repeat and each run is checked against another).
pub fn stage2_request(i: usize, datasets: &[String]) -> Value {
    let model = ["dh-", "dh--"][(i / 3) % 2];
    let solver = ["tr", "lm"][(i / 12) % 2];
    json!({
        "dataset_id": datasets[i % datasets.len()],
        "robot": "HP20D",
        "model": model,
        "calibrate_tool": (i / 6).is_multiple_of(2),
        "solver": solver,
        "seed": i,
    })
}

pub async fn upload_datasets(c: &reqwest::Client, url: &str) -> Vec<String> {
    let mut ids = Vec::new();
    for (rows, seed) in [(30, 11), (40, 12), (50, 13)] {
        let r = upload(c, url, &csv_3d(rows, seed)).await;
        assert_eq!(r.status(), 201);
        ids.push(
            r.json::<Value>().await.unwrap()["id"]
                .as_str()
                .unwrap()
                .to_owned(),
        );
    }
    ids
}

/// A new, empty PostgreSQL database on the test server `KINCAL_TEST_PG` names (scripts/test
/// starts one), as a URL; `None` when there is none, unless `KINCAL_REQUIRE_PG=1`, which makes
/// that a failure rather than a skip.
pub async fn pg_database() -> Option<String> {
    let Ok(server) = std::env::var("KINCAL_TEST_PG") else {
        assert!(
            std::env::var("KINCAL_REQUIRE_PG").as_deref() != Ok("1"),
            "KINCAL_REQUIRE_PG=1 but no KINCAL_TEST_PG: start one with scripts/pg.sh"
        );
        eprintln!("skipped: no PostgreSQL server (set KINCAL_TEST_PG, or run scripts/test)");
        return None;
    };
    Some(create_pg_database(&server).await)
}

/// Creates a new, empty database on the PostgreSQL server `server` (a URL without a database
/// name, whose user may CREATE DATABASE); its URL.
pub async fn create_pg_database(server: &str) -> String {
    kincal::db::testing::create_postgres_database(server)
        .await
        .expect("the test PostgreSQL server answers and makes a database")
}

/// Submits a job, waiting out a 503 (the node's compute slots that check a request are taken)
/// for its Retry-After; the job's path (`/api/jobs/<id>`).
pub async fn submit_accepted(c: &reqwest::Client, url: &str, body: &Value) -> String {
    loop {
        let r = submit(c, url, body).await;
        if r.status() == 503 {
            let wait = r
                .headers()
                .get("retry-after")
                .and_then(|v| v.to_str().ok()?.parse().ok());
            tokio::time::sleep(Duration::from_secs(wait.unwrap_or(1))).await;
            continue;
        }
        let location = r.headers().get("location").cloned();
        assert_eq!(r.status(), 202, "{}", r.text().await.unwrap());
        return location.unwrap().to_str().unwrap().to_owned();
    }
}

/// API node B reads queued job `path` (so that its view is cached), node A cancels it: how long
/// from A's answer until a poll of B shows the job finished, and B's view then.
pub async fn cancel_seen_across(
    c: &reqwest::Client,
    url_a: &str,
    url_b: &str,
    path: &str,
) -> (Duration, Value) {
    assert_eq!(get(c, &format!("{url_b}{path}")).await["status"], "queued");
    let r = c
        .post(format!("{url_a}{path}/cancel"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    let t = Instant::now();
    loop {
        let v = get(c, &format!("{url_b}{path}")).await;
        if finished(&v) {
            return (t.elapsed(), v);
        }
        assert!(
            t.elapsed() < Duration::from_secs(30),
            "{path} never showed on node B"
        );
    }
}

pub fn finished(j: &Value) -> bool {
    !matches!(j["status"].as_str(), Some("queued" | "running"))
}
