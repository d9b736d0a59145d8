//! `kincal users` and `kincal audit` on a database file, and `serve` with accounts.

use serde_json::Value;
use std::io::BufRead;
use std::path::Path;
use std::process::{Command, Output, Stdio};

fn kincal(db: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(args)
        .arg("--db")
        .arg(db)
        .env_remove("KINCAL_DB")
        .env_remove("KINCAL_TOKEN")
        .env_remove("KINCAL_INSECURE_OPEN")
        .output()
        .unwrap()
}

fn ok(db: &Path, args: &[&str]) -> String {
    let out = kincal(db, args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// The token `users add` or `users rotate` printed: the last line of stdout.
fn token_of(stdout: &str) -> String {
    stdout.lines().last().expect("a line").to_owned()
}

#[test]
fn users_add_prints_a_token_once_and_stores_only_its_hash() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("k.db");
    let admin = token_of(&ok(&db, &["users", "add", "ada", "--role", "admin"]));
    let op = token_of(&ok(&db, &["users", "add", "olga", "--role", "operator"]));
    assert!(admin.starts_with("kct_") && admin.len() == 68, "{admin}");
    assert_ne!(admin, op);
    // The database holds neither token.
    let mut bytes = std::fs::read(&db).unwrap();
    for side in ["-wal", "-shm"] {
        if let Ok(b) = std::fs::read(format!("{}{side}", db.display())) {
            bytes.extend(b);
        }
    }
    let text = String::from_utf8_lossy(&bytes);
    assert!(!text.contains(&admin[4..]) && !text.contains(&op[4..]));
    // Refusals.
    let out = kincal(&db, &["users", "add", "OLGA", "--role", "viewer"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("exists"));
    let out = kincal(&db, &["users", "add", "x", "--role", "root"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("viewer, operator or admin"));
    // List, rotate, revoke.
    let list: Value = serde_json::from_str(&ok(&db, &["users", "list", "--json"])).unwrap();
    let names: Vec<&str> = list
        .as_array()
        .unwrap()
        .iter()
        .map(|u| u["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["ada", "olga"]);
    assert!(list[0].get("token").is_none());
    let new = token_of(&ok(&db, &["users", "rotate", "olga"]));
    assert_ne!(new, op);
    ok(&db, &["users", "revoke", "olga"]);
    let table = ok(&db, &["users", "list"]);
    assert!(
        table
            .lines()
            .any(|l| l.starts_with("olga") && l.contains("revoked")),
        "{table}"
    );
    let out = kincal(&db, &["users", "revoke", "nobody"]);
    assert!(!out.status.success());
    // Every change is in the audit log, as the command line's.
    let audit = ok(&db, &["audit", "--json"]);
    let entries: Vec<Value> = audit
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let actions: Vec<&str> = entries
        .iter()
        .map(|e| e["action"].as_str().unwrap())
        .collect();
    assert_eq!(
        actions,
        [
            "user.revoke",
            "user.revoke",
            "user.rotate",
            "user.create",
            "user.create",
            "user.create"
        ],
        "{audit}"
    );
    assert_eq!(entries[0]["outcome"], "rejected");
    assert_eq!(entries[1]["resource"], "user olga");
    assert!(entries[1]["actor"].as_str().unwrap().starts_with("cli:"));
    assert_eq!(entries[1]["remote"], "cli");
    let only = ok(&db, &["audit", "--action", "user.rotate"]);
    assert_eq!(only.lines().count(), 2, "a header and one entry: {only}");
}

/// Starts `serve` on `addr`; returns the child and the URL it printed.
fn serve(db: &Path, addr: &str) -> (std::process::Child, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(["serve", "--addr", addr, "--workers", "1", "--db"])
        .arg(db)
        .env_remove("KINCAL_TOKEN")
        .env_remove("KINCAL_INSECURE_OPEN")
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line.trim().trim_start_matches("listening on ").to_owned();
    (child, url)
}

#[test]
fn with_an_account_serve_listens_on_the_network_and_asks_for_tokens() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("k.db");
    // No account yet: refused.
    let out = Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(["serve", "--addr", "0.0.0.0:0", "--db"])
        .arg(&db)
        .env_remove("KINCAL_TOKEN")
        .env_remove("KINCAL_INSECURE_OPEN")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let admin = token_of(&ok(&db, &["users", "add", "ada", "--role", "admin"]));
    let (mut child, url) = serve(&db, "0.0.0.0:0");
    assert!(url.starts_with("http://0.0.0.0:"), "{url}");
    let port = url.rsplit(':').next().unwrap().to_owned();
    let base = format!("http://127.0.0.1:{port}");
    let rt = tokio::runtime::Runtime::new().unwrap();
    let (anon, authed, health) = rt.block_on(async {
        let c = reqwest::Client::new();
        let anon = c
            .get(format!("{base}/api/jobs"))
            .send()
            .await
            .unwrap()
            .status();
        let authed = c
            .get(format!("{base}/api/me"))
            .bearer_auth(&admin)
            .send()
            .await
            .unwrap()
            .json::<Value>()
            .await
            .unwrap();
        let health = c
            .get(format!("{base}/healthz"))
            .send()
            .await
            .unwrap()
            .status();
        (anon, authed, health)
    });
    child.kill().unwrap();
    child.wait().unwrap();
    assert_eq!(anon, 401);
    assert_eq!(authed["name"], "ada");
    assert_eq!(authed["role"], "admin");
    assert_eq!(health, 200);
}

#[test]
fn audit_prints_control_characters_of_old_entries_escaped() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("k.db");
    ok(&db, &["users", "add", "ada", "--role", "admin"]);
    // An entry as an earlier release stored it: a percent-decoded path with an escape sequence
    // that clears the screen and forges a line of its own.
    let forged = "dataset \u{1b}[2J\u{1b}[H\n2026-01-01T00:00:00Z ada admin user.revoke";
    tokio::runtime::Runtime::new().unwrap().block_on(async {
        let pool = kincal::db::connect(&kincal::db::Location::File(db.clone()))
            .await
            .unwrap();
        let entry = kincal::db::audit::Entry {
            action: "dataset.delete".into(),
            method: "DELETE".into(),
            path: "/api/datasets/x".into(),
            resource: Some(forged.into()),
            status: 401,
            outcome: "refused".into(),
            detail: Some(forged.into()),
            ..Default::default()
        };
        kincal::db::testing::append_unescaped(&pool, &entry)
            .await
            .unwrap();
        pool.close().await;
    });
    let table = ok(&db, &["audit"]);
    assert!(!table.contains('\u{1b}'), "{table:?}");
    assert_eq!(
        table.lines().count(),
        3,
        "a header and two entries: {table}"
    );
    assert!(
        table.contains("dataset \\u{1b}[2J\\u{1b}[H\\u{a}2026-01-01T00:00:00Z ada"),
        "{table}"
    );
}

#[test]
fn audit_archive_moves_the_entries_before_a_date_to_a_new_file() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("k.db");
    ok(&db, &["users", "add", "ada", "--role", "admin"]);
    tokio::runtime::Runtime::new().unwrap().block_on(async {
        let pool = kincal::db::connect(&kincal::db::Location::File(db.clone()))
            .await
            .unwrap();
        for day in 1..=3 {
            let entry = kincal::db::audit::Entry {
                actor: Some("olga".into()),
                action: "job.create".into(),
                method: "POST".into(),
                path: "/api/jobs".into(),
                status: 202,
                outcome: "ok".into(),
                ..Default::default()
            };
            let at = format!("2019-03-0{day}T10:00:00.000Z");
            kincal::db::testing::append_at(&pool, &entry, &at)
                .await
                .unwrap();
        }
        pool.close().await;
    });
    let file = dir.path().join("2019.jsonl");
    let to = file.to_str().unwrap();
    let out = ok(
        &db,
        &["audit", "archive", "--before", "2020-01-01", "--to", to],
    );
    assert!(
        out.contains("archived 3 entries before 2020-01-01"),
        "{out}"
    );
    let archived: Vec<Value> = std::fs::read_to_string(&file)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(archived.len(), 3);
    assert!(archived.iter().all(|e| e["actor"] == "olga"));
    let log: Vec<Value> = ok(&db, &["audit", "--json"])
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let actions: Vec<&str> = log.iter().map(|e| e["action"].as_str().unwrap()).collect();
    assert_eq!(actions, ["audit.archive", "user.create"], "newest first");
    assert!(log[0]["actor"].as_str().unwrap().starts_with("cli:"));
    assert!(log[0]["detail"].as_str().unwrap().contains("2019.jsonl"));
    // Never over a file, never the future.
    let again = kincal(
        &db,
        &["audit", "archive", "--before", "2021-01-01", "--to", to],
    );
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists"));
    let future = dir.path().join("future.jsonl");
    let later = kincal(
        &db,
        &[
            "audit",
            "archive",
            "--before",
            "2999-01-01",
            "--to",
            future.to_str().unwrap(),
        ],
    );
    assert!(!later.status.success());
    assert!(String::from_utf8_lossy(&later.stderr).contains("later than now"));
    assert!(!future.exists());
}

#[test]
fn log_format_json_writes_one_json_object_a_line() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args([
            "--log-format",
            "json",
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--db",
        ])
        .arg(dir.path().join("k.db"))
        .env_remove("KINCAL_TOKEN")
        .env_remove("RUST_LOG")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(child.stderr.take().unwrap()).lines();
    let first = lines.next().unwrap().unwrap();
    let _ = child.kill();
    let _ = child.wait();
    let line: Value = serde_json::from_str(&first).expect(&first);
    assert_eq!(line["level"], "INFO", "{line}");
    assert!(
        line["timestamp"].is_string() && line["target"].is_string(),
        "{line}"
    );
    assert!(line["fields"]["message"].is_string(), "{line}");
}
