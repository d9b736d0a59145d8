//! Audit retention: the archive moves old entries to a JSON-lines file and removes them in one
//! transaction, leaves a record of itself, and is the only way an entry leaves the log;
//! `--audit-keep-days` does it periodically.

use crate::helpers::spawn_app_with;
use kincal::db::archive::{ArchiveError, Archivist, archive};
use kincal::db::audit::{Entry, Filter, list};
use kincal::db::testing::{append_at, archive_guard_rows, erase_audit, rewrite_audit};
use serde_json::Value;
use std::path::Path;

const BOOT: &str = "boot-s3cret";

fn old_entry(i: usize) -> Entry {
    Entry {
        actor: Some(format!("ana{i}")),
        action: "dataset.create".into(),
        method: "POST".into(),
        path: format!("/api/datasets?n={i}"),
        status: 201,
        outcome: "ok".into(),
        ..Default::default()
    }
}

async fn all(pool: &kincal::db::Db) -> Vec<Entry> {
    list(pool, &Filter::default(), 100_000).await.unwrap()
}

fn lines(file: &Path) -> Vec<Value> {
    std::fs::read_to_string(file)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn by() -> Archivist {
    Archivist {
        actor: "cli:test".into(),
        path: "kincal audit archive".into(),
        remote: "cli".into(),
    }
}

#[tokio::test]
async fn archive_moves_old_entries_to_a_file_records_itself_and_is_the_only_delete() {
    let dir = tempfile::tempdir().unwrap();
    let app = spawn_app_with(|a| a.token = Some(BOOT.into())).await;
    for i in 0..1500 {
        let at = format!("2020-01-{:02}T00:00:00.000Z", 1 + i % 28);
        append_at(&app.pool, &old_entry(i), &at).await.unwrap();
    }
    append_at(&app.pool, &old_entry(9999), "2021-06-01T00:00:00.000Z")
        .await
        .unwrap();
    // A write through the API: a recent entry that stays.
    let r = app
        .client
        .delete(app.url("/api/robots/none"))
        .bearer_auth(BOOT)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 404);
    let before_count = all(&app.pool).await.len();
    assert_eq!(before_count, 1502);

    let file = dir.path().join("2020.jsonl");
    let done = archive(&app.pool, "2021-01-01", &file, &by())
        .await
        .unwrap()
        .unwrap();
    assert_eq!(done.entries, 1500);
    let archived = lines(&file);
    assert_eq!(
        archived.len(),
        1500,
        "every entry before the date, one a line"
    );
    assert!(archived.iter().all(|e| e["at"].as_str().unwrap() < "2021"));
    let ids: Vec<i64> = archived.iter().map(|e| e["id"].as_i64().unwrap()).collect();
    assert!(ids.windows(2).all(|w| w[0] < w[1]), "in id order");
    assert_eq!(archived[0]["actor"], "ana0");

    let left = all(&app.pool).await;
    assert_eq!(
        left.len(),
        3,
        "the 2021 entry, the API's and the archive's record"
    );
    let record = &left[0];
    assert_eq!(record.action, "audit.archive");
    assert_eq!(record.actor.as_deref(), Some("cli:test"));
    let detail = record.detail.as_deref().unwrap();
    assert!(
        detail.contains("1500 entries before 2021-01-01") && detail.contains("2020.jsonl"),
        "{detail}"
    );
    assert_eq!(archive_guard_rows(&app.pool).await.unwrap(), 0);

    // Still append-only for everything else.
    for (sql, refused) in [
        ("UPDATE", rewrite_audit(&app.pool).await),
        ("DELETE", erase_audit(&app.pool).await),
    ] {
        let e = refused.unwrap_err().to_string();
        assert!(e.contains("append-only"), "{sql}: {e}");
    }
    assert_eq!(all(&app.pool).await.len(), 3);

    // Never over a file, never the future, nothing written when there is nothing.
    let again = archive(&app.pool, "2022-01-01", &file, &by()).await;
    assert!(matches!(again, Err(ArchiveError::Exists(_))), "{again:?}");
    let future = archive(&app.pool, "2999-01-01", &dir.path().join("f"), &by()).await;
    assert!(
        matches!(future, Err(ArchiveError::Future { .. })),
        "{future:?}"
    );
    let none = dir.path().join("none.jsonl");
    assert!(
        archive(&app.pool, "2000-01-01", &none, &by())
            .await
            .unwrap()
            .is_none()
    );
    assert!(!none.exists());
    assert_eq!(all(&app.pool).await.len(), 3);
}

#[tokio::test]
async fn a_failed_archive_removes_its_file_and_keeps_every_entry() {
    let dir = tempfile::tempdir().unwrap();
    let app = spawn_app_with(|_| {}).await;
    for i in 0..10 {
        append_at(&app.pool, &old_entry(i), "2020-01-01T00:00:00.000Z")
            .await
            .unwrap();
    }
    // A directory that does not exist: the file cannot be made.
    let file = dir.path().join("missing").join("a.jsonl");
    let failed = archive(&app.pool, "2021-01-01", &file, &by()).await;
    assert!(
        matches!(failed, Err(ArchiveError::File { .. })),
        "{failed:?}"
    );
    assert_eq!(all(&app.pool).await.len(), 10);
    assert_eq!(archive_guard_rows(&app.pool).await.unwrap(), 0);
}

#[tokio::test]
async fn serve_with_audit_keep_days_archives_old_entries_at_start() {
    let dir = tempfile::tempdir().unwrap();
    let archives = dir.path().join("archives");
    // A database that has run for years: entries from 2001 and from yesterday.
    let location = crate::helpers::fresh_db(dir.path()).await;
    let pool = kincal::db::connect(&location).await.unwrap();
    for i in 0..5 {
        append_at(&pool, &old_entry(i), "2001-02-03T04:05:06.000Z")
            .await
            .unwrap();
    }
    let yesterday = kincal::db::archive::days_ago(&pool, 1).await.unwrap() + "T00:00:00.000Z";
    append_at(&pool, &old_entry(7), &yesterday).await.unwrap();
    pool.close().await;
    let (db, to) = (location.clone(), archives.clone());
    let app = spawn_app_with(move |a| {
        a.db = db;
        a.token = Some(BOOT.into());
        a.audit_keep_days = Some(30);
        a.audit_archive_dir = Some(to);
    })
    .await;
    // The sweep runs at start: the record appears once the archive has committed.
    let mut left = Vec::new();
    for _ in 0..1000 {
        left = all(&app.pool).await;
        if left.iter().any(|e| e.action == "audit.archive") {
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(20)).await;
    }
    let record = left
        .iter()
        .find(|e| e.action == "audit.archive")
        .expect("archived");
    assert_eq!(record.actor.as_deref(), Some("(server)"));
    assert_eq!(left.len(), 2, "yesterday's entry and the record: {left:?}");
    let files: Vec<_> = std::fs::read_dir(&archives)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let name = files[0].file_name().unwrap().to_str().unwrap().to_owned();
    assert!(
        name.starts_with("kincal-audit-before-20") && name.ends_with(".jsonl"),
        "{name}"
    );
    assert_eq!(lines(&files[0]).len(), 5);
}
