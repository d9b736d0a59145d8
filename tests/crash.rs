//! SIGKILL the server while a Stage 1 job runs, start it again on the same database: the job
//! finishes exactly once, earlier datasets and results are intact, and the file is sound. The
//! killed run's lease must expire first (startup recovers only expired leases), so it is short.

use serde_json::{Value, json};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

/// Kills the server if the test fails half-way, so no orphan keeps computing.
struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `kincal serve` on `db`; returns the process (the caller waits on it) and its base URL,
/// read from the line it prints once listening.
#[allow(clippy::zombie_processes)]
fn start_server(db: &Path, lease_secs: f64) -> (Server, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(["serve", "--addr", "127.0.0.1:0", "--workers", "1"])
        .arg("--db")
        .arg(db)
        .arg("--lease-secs")
        .arg(lease_secs.to_string())
        .env_remove("KINCAL_TOKEN")
        .stdout(Stdio::piped())
        .stderr(if std::env::var_os("CRASH_TEST_LOG").is_some() {
            Stdio::inherit()
        } else {
            Stdio::null()
        })
        .spawn()
        .expect("server starts");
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
            // Keep draining stdout so the server never blocks on a full pipe.
            std::thread::spawn(move || std::io::copy(&mut out, &mut std::io::sink()));
            return (Server(child), url);
        }
    }
}

fn csv_3d(rows: usize) -> String {
    use rand::{Rng, SeedableRng};
    let robot = kincal::calib::robots::find_preset("HP20D").unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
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

async fn get(c: &reqwest::Client, url: &str) -> Value {
    c.get(url).send().await.unwrap().json().await.unwrap()
}

async fn wait_until(c: &reqwest::Client, url: &str, done: impl Fn(&Value) -> bool) -> Value {
    for _ in 0..20_000 {
        let v = get(c, url).await;
        if done(&v) {
            return v;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("{url} never reached the expected state");
}

fn finished(j: &Value) -> bool {
    !matches!(j["status"].as_str(), Some("queued" | "running"))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_job_killed_mid_run_finishes_exactly_once_after_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("kincal.db");
    let c = reqwest::Client::new();
    // Enough points and starts that Stage 1 runs for seconds, so the kill lands mid-run.
    let csv = csv_3d(60);

    let (mut server, url) = start_server(&db, 2.0);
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
    let ds_id = ds["id"].as_i64().unwrap();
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
            r["id"].as_i64().expect("job accepted")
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

    let (mut server, url) = start_server(&db, 1.0);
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

    // Graceful stop (SIGTERM), then check the file.
    let pid = server.0.id().to_string();
    Command::new("kill").args(["-TERM", &pid]).status().unwrap();
    assert!(
        server.0.wait().unwrap().success(),
        "SIGTERM stops the server cleanly"
    );
    let pool = kincal::db::connect(&db).await.unwrap();
    assert_eq!(kincal::db::integrity_check(&pool).await.unwrap(), "ok");
    let (n, attempts): (i64, i64) =
        sqlx::query_as("SELECT COUNT(*), SUM(attempt) FROM jobs WHERE result IS NOT NULL")
            .fetch_one(&pool)
            .await
            .unwrap();
    assert_eq!((n, attempts), (2, 3));
}
