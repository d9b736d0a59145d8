//! `spawn_app`: the real server on port 0 with a fresh database, plus CSV generators.
//!
//! The database is a SQLite file, or with `KINCAL_TEST_BACKEND=postgres` a new PostgreSQL
//! database on the server `KINCAL_TEST_PG` names (`scripts/test` runs this suite both ways).

use kincal::calib::kinematics::tool_point;
use kincal::calib::robots::find_preset;
use kincal::config::ServeArgs;
use kincal::startup::Application;
use rand::{Rng, SeedableRng};
use reqwest::{Client, Response};
use serde_json::{Value, json};

pub struct TestApp {
    pub address: String,
    pub client: Client,
    pub pool: kincal::db::Db,
    pub token: Option<String>,
    _dir: tempfile::TempDir,
}

pub async fn spawn_app() -> TestApp {
    spawn_app_with(|_| {}).await
}

pub async fn spawn_app_with(tweak: impl FnOnce(&mut ServeArgs)) -> TestApp {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::from_env("TEST_LOG"))
        .with_test_writer()
        .try_init();
    let dir = tempfile::tempdir().expect("temp dir");
    let mut args = ServeArgs::defaults();
    args.addr = "127.0.0.1:0".parse().unwrap();
    args.db = fresh_db(dir.path()).await;
    args.static_dir = dir.path().join("static");
    args.workers = Some(2);
    tweak(&mut args);
    let token = args.token.clone();
    let app = Application::build(args).await.expect("app builds");
    let address = format!("http://127.0.0.1:{}", app.port());
    let pool = app.pool();
    tokio::spawn(app.run_until_stopped());
    TestApp {
        address,
        client: Client::new(),
        pool,
        token,
        _dir: dir,
    }
}

/// Whether this run of the suite is on PostgreSQL.
pub fn on_postgres() -> bool {
    std::env::var("KINCAL_TEST_BACKEND").is_ok_and(|b| b == "postgres")
}

/// A new, empty database: a file in `dir`, or on PostgreSQL a database of its own.
pub async fn fresh_db(dir: &std::path::Path) -> kincal::db::Location {
    if !on_postgres() {
        return kincal::db::Location::File(dir.join("kincal.db"));
    }
    let server = std::env::var("KINCAL_TEST_PG")
        .expect("KINCAL_TEST_BACKEND=postgres needs KINCAL_TEST_PG, a server URL (scripts/pg.sh)");
    crate::server::create_pg_database(&server)
        .await
        .parse()
        .expect("a postgres URL")
}

impl TestApp {
    pub fn url(&self, path: &str) -> String {
        format!("{}{}", self.address, path)
    }

    fn auth(&self, rb: reqwest::RequestBuilder) -> reqwest::RequestBuilder {
        match &self.token {
            Some(t) => rb.bearer_auth(t),
            None => rb,
        }
    }

    pub async fn get(&self, path: &str) -> Response {
        let rb = self.client.get(self.url(path));
        self.auth(rb).send().await.expect("request")
    }

    pub async fn get_json(&self, path: &str) -> Value {
        let resp = self.get(path).await;
        assert_eq!(resp.status(), 200, "GET {path}");
        resp.json().await.expect("json")
    }

    pub async fn post_json(&self, path: &str, body: &Value) -> Response {
        let rb = self.client.post(self.url(path)).json(body);
        self.auth(rb).send().await.expect("request")
    }

    pub async fn post_raw(&self, path: &str, ctype: &str, body: Vec<u8>) -> Response {
        let rb = self
            .client
            .post(self.url(path))
            .header("content-type", ctype)
            .body(body);
        self.auth(rb).send().await.expect("request")
    }

    pub async fn delete(&self, path: &str) -> Response {
        let rb = self.client.delete(self.url(path));
        self.auth(rb).send().await.expect("request")
    }

    pub async fn upload_csv(&self, csv: &str) -> Response {
        self.post_raw(
            "/api/datasets?name=test",
            "text/csv",
            csv.as_bytes().to_vec(),
        )
        .await
    }

    /// Posts a multipart form to `/api/datasets`.
    pub async fn upload_form(&self, form: reqwest::multipart::Form) -> Response {
        let rb = self.client.post(self.url("/api/datasets")).multipart(form);
        self.auth(rb).send().await.expect("request")
    }

    /// Uploads a CSV that must be accepted; returns its id.
    pub async fn dataset(&self, csv: &str) -> String {
        let resp = self.upload_csv(csv).await;
        assert_eq!(resp.status(), 201);
        id_of(&resp.json::<Value>().await.unwrap())
    }

    /// Submits a job that must be accepted; returns its id.
    pub async fn submit(&self, body: Value) -> String {
        let resp = self.post_json("/api/jobs", &body).await;
        let status = resp.status();
        let text = resp.text().await.unwrap();
        assert_eq!(status, 202, "submit failed: {text}");
        id_of(&serde_json::from_str::<Value>(&text).unwrap())
    }

    pub async fn dataset_count(&self) -> usize {
        self.get_json("/api/datasets")
            .await
            .as_array()
            .unwrap()
            .len()
    }

    pub async fn job_count(&self) -> usize {
        self.get_json("/api/jobs").await.as_array().unwrap().len()
    }

    /// Polls a job until it has finished (gives up after many polls, without timing anything).
    pub async fn wait_finished(&self, id: impl std::fmt::Display) -> Value {
        for _ in 0..6000 {
            let job = self.get_json(&format!("/api/jobs/{id}")).await;
            if !matches!(job["status"].as_str(), Some("queued" | "running")) {
                return job;
            }
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
        panic!("job {id} never finished");
    }

    /// `wait_finished` with another caller's token.
    pub async fn wait_finished_as(&self, id: impl std::fmt::Display, token: &str) -> Value {
        for _ in 0..6000 {
            let resp = self
                .client
                .get(self.url(&format!("/api/jobs/{id}")))
                .bearer_auth(token)
                .send()
                .await
                .expect("request");
            assert_eq!(resp.status(), 200);
            let job: Value = resp.json().await.expect("json");
            if !matches!(job["status"].as_str(), Some("queued" | "running")) {
                return job;
            }
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
        panic!("job {id} never finished");
    }

    /// Polls a running job until its progress is above zero.
    pub async fn wait_progress(&self, id: impl std::fmt::Display) -> Value {
        for _ in 0..6000 {
            let job = self.get_json(&format!("/api/jobs/{id}")).await;
            assert!(
                matches!(job["status"].as_str(), Some("queued" | "running")),
                "{job}"
            );
            if job["progress"].as_f64().is_some_and(|p| p > 0.0) {
                return job;
            }
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        }
        panic!("job {id} never advanced");
    }

    pub async fn wait_status(&self, id: impl std::fmt::Display, status: &str) -> Value {
        for _ in 0..6000 {
            let job = self.get_json(&format!("/api/jobs/{id}")).await;
            if job["status"] == status {
                return job;
            }
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        }
        panic!("job {id} never reached {status}");
    }
}

/// The public id (a UUID) of a created dataset or job, from its body.
pub fn id_of(body: &Value) -> String {
    let id = body["id"]
        .as_str()
        .unwrap_or_else(|| panic!("no id in {body}"));
    assert!(uuid::Uuid::parse_str(id).is_ok(), "id {id} is not a UUID");
    id.to_owned()
}

pub async fn error_of(resp: Response) -> String {
    let body: Value = resp.json().await.expect("error body is JSON");
    body["error"].as_str().expect("error field").to_owned()
}

/// A multipart `file` part holding `csv`, sent as `file_name`.
pub fn file_part(csv: &str, file_name: &str) -> reqwest::multipart::Part {
    reqwest::multipart::Part::bytes(csv.as_bytes().to_vec()).file_name(file_name.to_owned())
}

/// `csv` with the cell at 0-based `line` and `column` replaced by `value`.
pub fn with_cell(csv: &str, line: usize, column: usize, value: &str) -> String {
    let mut lines: Vec<String> = csv.lines().map(str::to_owned).collect();
    let mut cells: Vec<&str> = lines[line].split(',').collect();
    cells[column] = value;
    lines[line] = cells.join(",");
    lines.join("\n") + "\n"
}

/// Joint readings (degrees) for `rows` configurations, uniform in +-60 degrees.
fn joint_rows(rows: usize, seed: u64) -> Vec<[f64; 6]> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    (0..rows)
        .map(|_| std::array::from_fn(|_| rng.gen_range(-60.0..60.0)))
        .collect()
}

fn hp20d_point(q_deg: &[f64; 6]) -> [f64; 3] {
    let robot = find_preset("HP20D").unwrap();
    let q: Vec<f64> = q_deg.iter().map(|v| v.to_radians()).collect();
    let p = tool_point(&robot.geometry(), &q);
    [p.x, p.y, p.z]
}

/// A 3D calibration file of the nominal HP20D.
pub fn csv_3d(rows: usize) -> String {
    let mut s = String::from("q1,q2,q3,q4,q5,q6,x,y,z\n");
    for q in joint_rows(rows, 7) {
        let p = hp20d_point(&q);
        let qs: Vec<String> = q.iter().map(|v| format!("{v:.4}")).collect();
        s += &format!("{},{:.4},{:.4},{:.4}\n", qs.join(","), p[0], p[1], p[2]);
    }
    s
}

/// A 1D calibration file of the nominal HP20D, distances to an encoder at (900, 300, 200).
pub fn csv_1d(rows: usize) -> String {
    let mut s = String::from("q1,q2,q3,q4,q5,q6,r\n");
    for q in joint_rows(rows, 11) {
        let p = hp20d_point(&q);
        let r = ((p[0] - 900.0).powi(2) + (p[1] - 300.0).powi(2) + (p[2] - 200.0).powi(2)).sqrt();
        let qs: Vec<String> = q.iter().map(|v| format!("{v:.4}")).collect();
        s += &format!("{},{r:.4}\n", qs.join(","));
    }
    s
}

/// A dataset large enough that Stage 1 with 1000 starts runs for many seconds even in release
/// builds, for tests that need a job to stay running.
pub fn heavy_csv() -> String {
    csv_1d(200)
}

/// A Stage 1 job that runs until cancelled (in any test's lifetime).
pub fn heavy_job(dataset_id: impl std::fmt::Display) -> Value {
    job(dataset_id, json!({ "stage": "assess", "starts": 1000 }))
}

pub fn job(dataset_id: impl std::fmt::Display, extra: Value) -> Value {
    let dataset_id = dataset_id.to_string();
    let mut body = json!({ "dataset_id": dataset_id, "robot": "HP20D", "model": "dh-" });
    for (k, v) in extra.as_object().unwrap() {
        body[k] = v.clone();
    }
    body
}
