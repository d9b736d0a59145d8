//! What a client without a token can make the server store: a bounded, escaped record, and
//! past its allowance of failed authentications one record per burst, answered 429.

use crate::helpers::{csv_3d, spawn_app_with};
use serde_json::Value;

const BOOT: &str = "boot-s3cret";

async fn audit_rows(app: &crate::helpers::TestApp) -> Vec<Value> {
    let r = app
        .client
        .get(app.url("/api/audit?limit=1000"))
        .bearer_auth(BOOT)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    r.json::<Vec<Value>>().await.unwrap()
}

#[tokio::test]
async fn a_flood_of_unauthenticated_long_paths_stores_a_bounded_record_and_gets_429() {
    let app = spawn_app_with(|a| {
        a.token = Some(BOOT.into());
        a.auth_failures_per_minute = 20;
    })
    .await;
    let long = format!("/api/{}", "a".repeat(60_000));
    let mut statuses = Vec::new();
    for _ in 0..200 {
        let r = app.client.post(app.url(&long)).send().await.unwrap();
        statuses.push(r.status().as_u16());
        if r.status() == 429 {
            let retry: u64 = r.headers()["retry-after"]
                .to_str()
                .unwrap()
                .parse()
                .unwrap();
            assert!((1..=60).contains(&retry), "Retry-After {retry}");
            let e: Value = r.json().await.unwrap();
            assert!(
                e["error"]
                    .as_str()
                    .unwrap()
                    .contains("failed authentications"),
                "{e}"
            );
        }
    }
    // The allowance (20 per minute, refilling while the loop runs) answers 401, the rest 429.
    let n401 = statuses.iter().filter(|s| **s == 401).count();
    let n429 = statuses.iter().filter(|s| **s == 429).count();
    assert!((20..=30).contains(&n401), "{n401} answered 401");
    assert_eq!(n401 + n429, 200, "{statuses:?}");
    // A valid token from the same address is never limited.
    let r = app
        .client
        .post(app.url("/api/datasets"))
        .bearer_auth(BOOT)
        .header("content-type", "text/csv")
        .body(csv_3d(20))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);

    let rows = audit_rows(&app).await;
    let refused: Vec<&Value> = rows.iter().filter(|e| e["actor"].is_null()).collect();
    // One row per 401, plus one per burst of 429s (the refills may split the 429s into a few).
    assert!(refused.len() <= n401 + 5, "{} rows", refused.len());
    let limited = refused
        .iter()
        .filter(|e| e["action"] == "auth.limited")
        .count();
    assert!((1..=5).contains(&limited), "{limited} burst records");
    let bytes: usize = refused.iter().map(|e| e.to_string().len()).sum();
    assert!(
        bytes < refused.len() * 2_000,
        "{bytes} bytes in {} rows",
        refused.len()
    );
    for e in &refused {
        let path = e["path"].as_str().unwrap();
        assert!(path.chars().count() <= 300, "{} characters", path.len());
        assert!(
            path.ends_with(" characters)") && path.contains("...(+59"),
            "{path}"
        );
    }
}

#[tokio::test]
async fn control_and_bidi_characters_of_a_refused_request_are_escaped_in_the_audit_log() {
    let app = spawn_app_with(|a| a.token = Some(BOOT.into())).await;
    let r = app
        .client
        .delete(app.url("/api/datasets/%1B%5B2J%0A2026-01-01%20ada%20user.revoke%E2%80%AEfdp.exe"))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 401);
    let rows = audit_rows(&app).await;
    let e = rows
        .iter()
        .find(|e| e["action"] == "dataset.delete")
        .expect("the refused delete is logged");
    let resource = e["resource"].as_str().unwrap();
    assert_eq!(
        resource,
        "dataset \\u{1b}[2J\\u{a}2026-01-01 ada user.revoke\\u{202e}fdp.exe"
    );
    let text = e.to_string();
    assert!(
        !text.contains('\u{1b}') && !text.contains('\u{202e}'),
        "{text}"
    );
}
