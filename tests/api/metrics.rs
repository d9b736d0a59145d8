//! `GET /metrics`: the Prometheus text format, read by the Prometheus client library's parser,
//! for an admin or the `--metrics-token`; HTTP series by route template, never by raw path.

use crate::helpers::{csv_3d, job, spawn_app_with};
use serde_json::json;
use std::collections::BTreeMap;
use std::io::Write;
use std::process::{Command, Stdio};

const ADMIN: &str = "admin-s3cret";
const SCRAPER: &str = "scrape-s3cret";

/// The reference parser: the Prometheus client library's (Debian's python3-prometheus-client,
/// which scripts/test installs), run on the system Python that package belongs to.
const PARSER: &str = r#"
import json, sys
from prometheus_client.parser import text_string_to_metric_families
for family in text_string_to_metric_families(sys.stdin.read()):
    for s in family.samples:
        print(json.dumps([family.type, s.name, s.labels, s.value]))
"#;

/// One sample: its family's type, its name, its labels and its value.
type Sample = (String, String, BTreeMap<String, String>, f64);

fn parse(text: &str) -> Vec<Sample> {
    let mut py = Command::new("/usr/bin/python3")
        .args(["-c", PARSER])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("/usr/bin/python3 (scripts/test installs python3-prometheus-client)");
    py.stdin.take().unwrap().write_all(text.as_bytes()).unwrap();
    let out = py.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "the Prometheus parser refused the text (or is missing: apt-get install \
         python3-prometheus-client): {}\n{text}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn value(s: &[Sample], name: &str, labels: &[(&str, &str)]) -> Option<f64> {
    let has = |x: &Sample| {
        labels
            .iter()
            .all(|(k, v)| x.2.get(*k).map(String::as_str) == Some(*v))
    };
    s.iter().find(|x| x.1 == name && has(x)).map(|x| x.3)
}

fn family_type<'a>(s: &'a [Sample], name: &str) -> Option<&'a str> {
    s.iter()
        .find(|x| x.1.starts_with(name))
        .map(|x| x.0.as_str())
}

#[tokio::test]
async fn metrics_report_jobs_requests_by_route_and_storage_to_an_admin_or_the_metrics_token() {
    let app = spawn_app_with(|a| {
        a.token = Some(ADMIN.into());
        a.metrics_token = Some(SCRAPER.into());
        a.max_db_mb = 50;
    })
    .await;
    let ds = app.dataset(&csv_3d(30)).await;
    let id = app.submit(job(&ds, json!({}))).await;
    assert_eq!(app.wait_finished(&id).await["status"], "succeeded");
    assert_eq!(app.get("/api/jobs/not-a-job").await.status(), 404);

    let scrape = |token: Option<&'static str>| {
        let rb = app.client.get(app.url("/metrics"));
        async move {
            match token {
                Some(t) => rb.bearer_auth(t),
                None => rb,
            }
            .send()
            .await
            .unwrap()
        }
    };
    assert_eq!(scrape(None).await.status(), 401);
    assert_eq!(scrape(Some("wrong")).await.status(), 401);
    let r = app
        .client
        .get(app.url("/api/datasets"))
        .bearer_auth(SCRAPER)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401, "the metrics token reads nothing else");
    assert_eq!(scrape(Some(ADMIN)).await.status(), 200);
    let r = scrape(Some(SCRAPER)).await;
    assert_eq!(r.status(), 200);
    let ctype = r.headers()["content-type"].to_str().unwrap().to_owned();
    assert!(ctype.starts_with("text/plain; version=0.0.4"), "{ctype}");
    let text = r.text().await.unwrap();
    let s = parse(&text);

    let jobs = [("state", "succeeded"), ("kind", "calibrate")];
    assert_eq!(value(&s, "kincal_jobs", &jobs), Some(1.0), "{text}");
    for name in [
        "kincal_job_duration_seconds",
        "kincal_job_queue_wait_seconds",
    ] {
        assert_eq!(
            value(&s, &format!("{name}_count"), &[("kind", "calibrate")]),
            Some(1.0),
            "{name}"
        );
        assert_eq!(family_type(&s, name), Some("histogram"), "{name}");
        let inf = [("kind", "calibrate"), ("le", "+Inf")];
        assert_eq!(
            value(&s, &format!("{name}_bucket"), &inf),
            Some(1.0),
            "{name}"
        );
    }
    let by_route = |route: &str, status: &str| {
        let labels = [("method", "GET"), ("route", route), ("status", status)];
        value(&s, "kincal_http_requests_total", &labels)
    };
    assert!(
        by_route("/api/jobs/{id}", "200").unwrap_or(0.0) >= 1.0,
        "{text}"
    );
    assert_eq!(by_route("/api/jobs/{id}", "404"), Some(1.0));
    assert_eq!(by_route("/metrics", "401"), Some(2.0));
    assert!(
        !text.contains(&id) && !text.contains("not-a-job"),
        "raw paths leak: {text}"
    );
    let latency = [("method", "POST"), ("route", "/api/datasets")];
    assert_eq!(
        value(&s, "kincal_http_request_duration_seconds_count", &latency),
        Some(1.0)
    );
    assert!(value(&s, "kincal_db_bytes", &[]).unwrap() > 0.0);
    assert_eq!(value(&s, "kincal_db_quota_bytes", &[]), Some(50e6));
    assert_eq!(value(&s, "kincal_unsaved_results", &[]), Some(0.0));
}
