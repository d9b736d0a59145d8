//! Limits (issue 13): slow clients cut off, a connection cap, caps on strings and bodies,
//! magnitudes, the export format, and the bounded synchronous computations.

use crate::helpers::{TestApp, csv_3d, error_of, job, spawn_app, spawn_app_with, with_cell};
use kincal::calib::robots::{find_preset, presets};
use serde_json::{Value, json};
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

fn port(app: &TestApp) -> u16 {
    app.address.rsplit(':').next().unwrap().parse().unwrap()
}

async fn connect(app: &TestApp) -> TcpStream {
    TcpStream::connect(("127.0.0.1", port(app))).await.unwrap()
}

/// Reads until the server closes the connection (or `within` passes); what it sent, and
/// whether it closed.
async fn read_until_closed(tcp: &mut TcpStream, within: Duration) -> (String, bool) {
    let mut out = Vec::new();
    let mut buf = [0u8; 4096];
    let deadline = tokio::time::Instant::now() + within;
    loop {
        match tokio::time::timeout_at(deadline, tcp.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return (String::from_utf8_lossy(&out).into(), true),
            Ok(Ok(n)) => out.extend_from_slice(&buf[..n]),
            Err(_) => return (String::from_utf8_lossy(&out).into(), false),
        }
    }
}

#[tokio::test]
async fn a_client_trickling_a_partial_header_is_disconnected_by_the_header_timeout() {
    let app = spawn_app_with(|a| a.header_read_timeout_secs = 1.0).await;
    let mut tcp = connect(&app).await;
    tcp.write_all(b"GET /healthz HTTP/1.1\r\nHost: kincal\r\n")
        .await
        .unwrap();
    let started = Instant::now();
    // One header line every 200 ms, for at most 20 s: the header never ends.
    let mut closed = false;
    for i in 0..100 {
        tokio::time::sleep(Duration::from_millis(200)).await;
        if tcp
            .write_all(format!("X-Slow-{i}: x\r\n").as_bytes())
            .await
            .is_err()
        {
            closed = true;
            break;
        }
        let mut probe = [0u8; 1];
        if let Ok(Ok(0)) =
            tokio::time::timeout(Duration::from_millis(1), tcp.read(&mut probe)).await
        {
            closed = true;
            break;
        }
    }
    assert!(closed, "the server kept a never-ending header open");
    // Generous upper bound: the timeout is 1 s, the trickle would last 20 s.
    assert!(
        started.elapsed() < Duration::from_secs(10),
        "{:?}",
        started.elapsed()
    );
    // The server still serves others.
    assert_eq!(app.get("/healthz").await.status(), 200);
}

#[tokio::test]
async fn an_idle_connection_that_sends_nothing_is_closed_too() {
    let app = spawn_app_with(|a| a.header_read_timeout_secs = 1.0).await;
    let mut tcp = connect(&app).await;
    let (_, closed) = read_until_closed(&mut tcp, Duration::from_secs(10)).await;
    assert!(closed, "an idle connection stayed open for 10 s");
}

#[tokio::test]
async fn a_trickled_upload_is_cut_off_by_the_upload_deadline_and_nothing_is_stored() {
    let app = spawn_app_with(|a| a.upload_timeout_secs = 1.0).await;
    let mut tcp = connect(&app).await;
    tcp.write_all(
        b"POST /api/datasets?name=slow HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: text/csv\r\nContent-Length: 100000\r\n\r\nq1,q2,q3,q4,q5,q6,x,y,z\n",
    )
    .await
    .unwrap();
    let started = Instant::now();
    // One byte every 100 ms on the write half (100 kB would take hours), reading the other.
    let (mut rd, mut wr) = tcp.into_split();
    let writer = tokio::spawn(async move {
        for _ in 0..200 {
            tokio::time::sleep(Duration::from_millis(100)).await;
            if wr.write_all(b"1").await.is_err() {
                break;
            }
        }
    });
    let mut out = Vec::new();
    let mut buf = [0u8; 1024];
    let got = tokio::time::timeout(Duration::from_secs(15), async {
        loop {
            match rd.read(&mut buf).await {
                Ok(0) | Err(_) => break,
                Ok(n) => out.extend_from_slice(&buf[..n]),
            }
        }
    })
    .await;
    writer.abort();
    assert!(
        got.is_ok(),
        "the trickled upload was not cut off within 15 s"
    );
    let text = String::from_utf8_lossy(&out);
    assert!(text.starts_with("HTTP/1.1 408"), "answer: {text:?}");
    assert!(
        started.elapsed() < Duration::from_secs(10),
        "{:?}",
        started.elapsed()
    );
    assert_eq!(app.dataset_count().await, 0);
}

#[tokio::test]
async fn a_connection_beyond_the_cap_gets_503_and_service_resumes_when_one_closes() {
    let app = spawn_app_with(|a| a.max_connections = 2).await;
    let first = connect(&app).await;
    let _second = connect(&app).await;
    // Both are accepted and held (they send nothing; the header timeout is 30 s).
    tokio::time::sleep(Duration::from_millis(300)).await;
    let mut third = connect(&app).await;
    third
        .write_all(b"GET /healthz HTTP/1.1\r\nHost: kincal\r\n\r\n")
        .await
        .unwrap();
    let (answer, closed) = read_until_closed(&mut third, Duration::from_secs(10)).await;
    assert!(answer.starts_with("HTTP/1.1 503"), "answer: {answer:?}");
    assert!(
        answer.to_ascii_lowercase().contains("retry-after: 1"),
        "{answer}"
    );
    assert!(closed);
    drop(first);
    let mut ok = false;
    for _ in 0..100 {
        let client = reqwest::Client::new();
        if let Ok(r) = client.get(app.url("/healthz")).send().await
            && r.status() == 200
        {
            ok = true;
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(ok, "no request was served after a connection closed");
}

fn robot_named(name: &str) -> Value {
    let mut spec = serde_json::to_value(find_preset("HP20D").unwrap().to_spec()).unwrap();
    spec["name"] = json!(name);
    spec
}

#[tokio::test]
async fn oversize_fields_and_bodies_are_refused_and_nothing_is_stored() {
    let app = spawn_app().await;
    let ds = app.dataset(&csv_3d(40)).await;
    // The 1.5 MB robot name of the review: beyond the JSON body cap.
    let huge = "x".repeat(1_500_000);
    let resp = app
        .post_json("/api/jobs", &job(&ds, json!({ "robot": huge })))
        .await;
    assert_eq!(resp.status(), 413);
    assert!(error_of(resp).await.contains("--json-limit"));
    // Under the body cap, the field cap names the field and the limit.
    let long = format!("HP20D{}", "x".repeat(100_000));
    let resp = app
        .post_json("/api/jobs", &job(&ds, json!({ "robot": long })))
        .await;
    assert_eq!(resp.status(), 422);
    let msg = error_of(resp).await;
    assert!(msg.starts_with("robot:") && msg.contains("64"), "{msg}");
    assert!(
        msg.len() < 200,
        "the error echoes the field: {} bytes",
        msg.len()
    );
    let resp = app
        .post_json("/api/jobs", &job(&ds, json!({ "model": "d".repeat(5000) })))
        .await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.starts_with("model:"));
    let resp = app
        .post_json("/api/robots", &robot_named(&"r".repeat(100_000)))
        .await;
    assert_eq!(resp.status(), 422);
    assert_eq!(app.job_count().await, 0);
    assert_eq!(
        app.get_json("/api/robots").await.as_array().unwrap().len(),
        presets().len(),
        "only the presets"
    );
    // Padding is accepted but not stored: the request is kept normalised.
    let padded = format!("{}HP20D{}", " ".repeat(50_000), "\t".repeat(50_000));
    let id = app.submit(job(&ds, json!({ "robot": padded }))).await;
    let list = app.get_json("/api/jobs").await;
    let stored = &list.as_array().unwrap()[0]["request"];
    assert_eq!(stored["robot"], "HP20D", "{stored}");
    assert_eq!(stored["dataset_id"], ds);
    assert!(stored["seed"].is_u64());
    let one = app
        .get(&format!("/api/jobs/{id}"))
        .await
        .text()
        .await
        .unwrap();
    assert!(one.len() < 10_000, "the job view is {} bytes", one.len());
}

#[tokio::test]
async fn absurd_magnitudes_get_422_naming_the_field_and_the_limit() {
    let app = spawn_app().await;
    let mut robot = robot_named("huge");
    robot["joints"][0]["d"] = json!(1e300);
    let resp = app.post_json("/api/robots", &robot).await;
    assert_eq!(resp.status(), 422);
    let msg = error_of(resp).await;
    assert!(msg.contains("joint 1 d") && msg.contains("100000"), "{msg}");
    let mut robot = robot_named("twisted");
    robot["tool"]["rx"] = json!(-1e9);
    let resp = app.post_json("/api/robots", &robot).await;
    assert!(error_of(resp).await.contains("tool rx"));

    let ds = app.dataset(&csv_3d(40)).await;
    let resp = app
        .post_json("/api/jobs", &job(&ds, json!({ "tool_bound": 1e300 })))
        .await;
    assert_eq!(resp.status(), 422);
    let msg = error_of(resp).await;
    assert!(msg.contains("tool_bound") && msg.contains("1000"), "{msg}");
    let resp = app
        .post_json(
            "/api/jobs",
            &job(&ds, json!({ "bound_overrides": { "a1": 1e200 } })),
        )
        .await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("bound_overrides.a1"));
    let mut robot = robot_named("inline");
    robot["joints"][2]["a"] = json!(-2e5);
    let resp = app
        .post_json("/api/jobs", &job(&ds, json!({ "robot": robot })))
        .await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("joint 3 a"));

    let csv = with_cell(&csv_3d(40), 5, 6, "1e308");
    let resp = app.upload_csv(&csv).await;
    assert_eq!(resp.status(), 422);
    let body: Value = resp.json().await.unwrap();
    assert_eq!(body["line"], 6, "{body}");
    assert_eq!(body["column"], 7, "{body}");
    assert!(body["error"].as_str().unwrap().contains("100000"), "{body}");
    assert_eq!(app.job_count().await, 0);
    assert_eq!(app.dataset_count().await, 1);
}

async fn finished_stage2(app: &TestApp) -> String {
    let ds = app.dataset(&csv_3d(40)).await;
    let id = app
        .submit(job(&ds, json!({ "calibrate_tool": true })))
        .await;
    let done = app.wait_finished(&id).await;
    assert_eq!(done["status"], "succeeded", "{done}");
    id
}

/// `n` targets the robot cannot reach, each costing the solver its whole iteration budget.
pub(crate) fn unreachable_targets(n: usize) -> Value {
    let t: Vec<Value> = (0..n)
        .map(|i| json!({ "x": 5000.0 + i as f64, "y": 0.0, "z": 700.0, "rx": 10, "ry": 20, "rz": 30 }))
        .collect();
    json!({ "targets": t })
}

#[tokio::test]
async fn export_format_and_correction_targets_are_checked() {
    let app = spawn_app().await;
    let id = finished_stage2(&app).await;
    let resp = app
        .get(&format!("/api/jobs/{id}/export?format=%0acsv"))
        .await;
    assert_eq!(resp.status(), 400);
    let msg = error_of(resp).await;
    assert!(msg.contains("json, csv, urdf, pulses"), "{msg}");
    assert!(!msg.contains('\n'), "{msg:?}");
    let ok = app.get(&format!("/api/jobs/{id}/export?format=CSV")).await;
    assert_eq!(ok.status(), 200);
    assert!(
        ok.headers()["content-disposition"]
            .to_str()
            .unwrap()
            .ends_with("-csv.csv\"")
    );
    let path = format!("/api/jobs/{id}/correct");
    let resp = app
        .post_json(
            &path,
            &json!({ "targets": [ { "x": 1e300, "y": 0, "z": 0 } ] }),
        )
        .await;
    assert_eq!(resp.status(), 422);
    let msg = error_of(resp).await;
    assert!(
        msg.contains("target 1: x") && msg.contains("100000"),
        "{msg}"
    );
    let resp = app
        .post_json(
            &path,
            &json!({ "targets": [ { "q": [0, 0, 0, 0, 0, 1e9] } ] }),
        )
        .await;
    assert_eq!(resp.status(), 422);
    assert!(error_of(resp).await.contains("q[6]"));
    let resp = app.post_json(&path, &unreachable_targets(1001)).await;
    assert_eq!(resp.status(), 413);
    let msg = error_of(resp).await;
    assert!(
        msg.contains("1000") && msg.contains("--max-targets"),
        "{msg}"
    );
}

#[tokio::test]
async fn a_saturated_sync_endpoint_answers_503_and_a_timed_out_one_stops() {
    let app = spawn_app_with(|a| {
        a.max_sync_compute = Some(1);
        a.request_timeout_secs = 3;
        a.max_targets = 100_000;
        a.json_limit = 64 * 1024 * 1024;
    })
    .await;
    let id = finished_stage2(&app).await;
    let path = format!("/api/jobs/{id}/correct");
    // Over half a minute of work at normal priority (0.7 ms a target), were it not stopped.
    let big = unreachable_targets(50_000);
    let client = app.client.clone();
    let url = app.url(&path);
    // The long request retries while a short one holds the slot.
    let long = tokio::spawn(async move {
        loop {
            let resp = client.post(&url).json(&big).send().await;
            match resp {
                Ok(r) if r.status() == 503 => {
                    tokio::time::sleep(Duration::from_millis(10)).await;
                }
                other => return other,
            }
        }
    });
    tokio::time::sleep(Duration::from_millis(300)).await;
    let small = json!({ "targets": [ { "q": [10, 20, -10, 5, 30, 0] } ] });
    let mut busy = None;
    for _ in 0..200 {
        let resp = app.post_json(&path, &small).await;
        if resp.status() == 503 {
            busy = Some(resp);
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let Some(busy) = busy else {
        let long = long.await.unwrap().unwrap();
        panic!(
            "the only slot was never seen busy; the long request got {}",
            long.status()
        );
    };
    assert_eq!(busy.headers()["retry-after"], "1");
    assert!(error_of(busy).await.contains("busy"));
    let long = long.await.unwrap().unwrap();
    assert_eq!(long.status(), 408);
    // The timed-out correction stops at its next target and frees the slot.
    let timed_out = Instant::now();
    let mut freed = false;
    for _ in 0..200 {
        let resp = app.post_json(&path, &small).await;
        if resp.status() == 200 {
            freed = true;
            break;
        }
        assert_eq!(resp.status(), 503);
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert!(freed, "the slot stayed busy after the 408");
    assert!(timed_out.elapsed() < Duration::from_secs(15));
}

#[tokio::test]
async fn lists_page_with_a_cursor_and_a_capped_page_size() {
    let app = spawn_app().await;
    let mut ids = Vec::new();
    for _ in 0..5 {
        ids.push(app.dataset(&csv_3d(20)).await);
    }
    ids.reverse();
    let mut seen = Vec::new();
    let mut path = "/api/datasets?limit=2".to_string();
    for page in 0.. {
        let resp = app.get(&path).await;
        assert_eq!(resp.status(), 200);
        let next = resp
            .headers()
            .get("next-cursor")
            .map(|v| v.to_str().unwrap().to_owned());
        let items: Value = resp.json().await.unwrap();
        let items = items.as_array().unwrap();
        assert!(items.len() <= 2);
        seen.extend(items.iter().map(|d| d["id"].as_str().unwrap().to_owned()));
        match next {
            Some(c) => path = format!("/api/datasets?limit=2&cursor={c}"),
            None => break,
        }
        assert!(page < 5, "the pages never end");
    }
    assert_eq!(seen, ids);
    // A page is at most 1000 long, and an unreadable cursor is a 400.
    assert_eq!(
        app.get_json("/api/datasets?limit=100000")
            .await
            .as_array()
            .unwrap()
            .len(),
        5
    );
    let bad = app.get("/api/datasets?cursor=zz").await;
    assert_eq!(bad.status(), 400);
    assert!(error_of(bad).await.contains("cursor"));

    for name in ["arm b", "arm a"] {
        assert_eq!(
            app.post_json("/api/robots", &robot_named(name))
                .await
                .status(),
            201
        );
    }
    let mut names = Vec::new();
    let mut path = "/api/robots?limit=2".to_string();
    loop {
        let resp = app.get(&path).await;
        let next = resp
            .headers()
            .get("next-cursor")
            .map(|v| v.to_str().unwrap().to_owned());
        let items: Value = resp.json().await.unwrap();
        names.extend(
            items
                .as_array()
                .unwrap()
                .iter()
                .map(|r| r["name"].as_str().unwrap().to_owned()),
        );
        match next {
            Some(c) => path = format!("/api/robots?limit=2&cursor={c}"),
            None => break,
        }
        assert!(names.len() < 10);
    }
    let mut expected: Vec<String> = presets().iter().map(|r| r.name.clone()).collect();
    expected.extend(["arm a".to_string(), "arm b".to_string()]);
    assert_eq!(names, expected);

    let ds = ids[0].clone();
    let mut jobs = Vec::new();
    for _ in 0..3 {
        jobs.push(app.submit(job(&ds, json!({}))).await);
    }
    let first = app.get("/api/jobs?limit=2").await;
    let cursor = first.headers()["next-cursor"].to_str().unwrap().to_owned();
    let first: Value = first.json().await.unwrap();
    let second = app.get(&format!("/api/jobs?limit=2&cursor={cursor}")).await;
    assert!(second.headers().get("next-cursor").is_none());
    let second: Value = second.json().await.unwrap();
    let listed: Vec<String> = first
        .as_array()
        .unwrap()
        .iter()
        .chain(second.as_array().unwrap())
        .map(|j| j["id"].as_str().unwrap().to_owned())
        .collect();
    jobs.reverse();
    assert_eq!(listed, jobs);
}
