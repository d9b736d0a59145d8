//! Upgrades: each database under tests/fixtures/db/ was written by an earlier release's binary
//! (its README says which and how). Opened by this release, every dataset, job, result
//! document and saved robot reads back through the API as that release served it, the file
//! passes its integrity check and carries every migration; and the same after `kincal db copy`
//! into PostgreSQL (`KINCAL_TEST_PG`, see tests/scale.rs). A fixture of a release with accounts
//! also keeps them: every token authenticates as the same name and role, a revoked or wrong one
//! still gets 401, the owners read back, and every audit entry that release wrote is still there.

mod server;

use serde_json::Value;
use server::{pg_database, start_server};
use std::path::{Path, PathBuf};
use std::process::Command;

const TOKEN: &str = "upgrade-token";

/// Every `NAME.db` fixture with its `NAME.expected.json`.
fn fixtures() -> Vec<(PathBuf, Value)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/db");
    let mut out: Vec<(PathBuf, Value)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "db"))
        .map(|db| {
            let expected = db.with_extension("expected.json");
            let text = std::fs::read_to_string(&expected).expect("each fixture has its views");
            (db, serde_json::from_str(&text).unwrap())
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    assert!(
        out.len() >= 3,
        "the fixtures of three earlier releases, one with accounts: {out:?}"
    );
    out
}

/// A copy of the fixture to open (the committed file stays as the old release wrote it).
fn copy_of(fixture: &Path, dir: &Path) -> PathBuf {
    let db = dir.join("kincal.db");
    std::fs::copy(fixture, &db).unwrap();
    db
}

/// The token the checks read with: the fixture's admin account when its release had accounts
/// (the server then runs without `--token`), else the bootstrap token.
fn admin_token(expected: &Value) -> &str {
    match expected["accounts"].as_array() {
        None => TOKEN,
        Some(accounts) => accounts
            .iter()
            .find(|a| a["me"]["role"] == "admin")
            .and_then(|a| a["token"].as_str())
            .expect("a fixture with accounts has an admin"),
    }
}

/// `kincal serve`'s arguments for the fixture: `--token` only without accounts.
fn serve_args(expected: &Value) -> Vec<&'static str> {
    if expected["accounts"].is_array() {
        vec![]
    } else {
        vec!["--token", TOKEN]
    }
}

async fn get_as(c: &reqwest::Client, url: &str, token: &str) -> Value {
    let r = c.get(url).bearer_auth(token).send().await.unwrap();
    assert_eq!(r.status(), 200, "GET {url}");
    r.json().await.unwrap()
}

/// Everything the old release served reads back from the server at `url`.
async fn reads_back(url: &str, expected: &Value, what: &str) {
    let c = reqwest::Client::new();
    let token = admin_token(expected);
    let get = |c: &reqwest::Client, url: &str| {
        let (c, url) = (c.clone(), url.to_owned());
        async move { get_as(&c, &url, token).await }
    };
    let uid_of = datasets_read_back(&c, url, expected, what).await;
    let jobs = get(&c, &format!("{url}/api/jobs")).await;
    assert_eq!(
        jobs.as_array().unwrap().len(),
        expected["jobs"].as_array().unwrap().len()
    );
    for old in expected["jobs"].as_array().unwrap() {
        let listed = jobs
            .as_array()
            .unwrap()
            .iter()
            .find(|n| n["seed"] == old["seed"])
            .unwrap_or_else(|| panic!("{what}: job of seed {} is gone", old["seed"]));
        let new = get(
            &c,
            &format!("{url}/api/jobs/{}", listed["id"].as_str().unwrap()),
        )
        .await;
        job_matches(&new, old, &uid_of, what);
    }
    let robot = get(&c, &format!("{url}/api/robots/fixture-robot")).await;
    assert_eq!(
        robot["spec"], expected["robot"]["spec"],
        "{what}: the saved robot"
    );
    if let Some(owner) = expected["robot"].get("owner") {
        assert_eq!(&robot["owner"], owner, "{what}: the saved robot's owner");
    }
    if expected["accounts"].is_array() {
        accounts_read_back(&c, url, expected, what).await;
    }
}

/// The old release's datasets with their rows; the new id of each old one (by its JSON text).
async fn datasets_read_back(
    c: &reqwest::Client,
    url: &str,
    expected: &Value,
    what: &str,
) -> std::collections::HashMap<String, String> {
    let token = admin_token(expected);
    let datasets = get_as(c, &format!("{url}/api/datasets"), token).await;
    let mut uid_of = std::collections::HashMap::new();
    for d in expected["datasets"].as_array().unwrap() {
        let old = &d["view"];
        let new = datasets
            .as_array()
            .unwrap()
            .iter()
            .find(|n| n["name"] == old["name"])
            .unwrap_or_else(|| panic!("{what}: dataset {} is gone", old["name"]));
        for field in [
            "kind",
            "points",
            "joints",
            "targets",
            "created_at",
            "paired",
            "owner",
        ] {
            if field == "owner" && old.get(field).is_none() {
                continue; // a release without accounts
            }
            assert_eq!(
                new[field], old[field],
                "{what}: dataset {} {field}",
                old["name"]
            );
        }
        let id = new["id"].as_str().unwrap();
        uid_of.insert(old["id"].to_string(), id.to_owned());
        let csv = c
            .get(format!("{url}/api/datasets/{id}/csv"))
            .bearer_auth(token);
        let csv = csv.send().await.unwrap().text().await.unwrap();
        let rows = csv.lines().filter(|l| !l.trim().is_empty()).count() - 1;
        assert_eq!(
            Some(rows as u64),
            d["csv_rows"].as_u64(),
            "{what}: rows of {id}"
        );
    }
    uid_of
}

/// A release with accounts: its tokens, owners and audit log, as it served them.
async fn accounts_read_back(c: &reqwest::Client, url: &str, expected: &Value, what: &str) {
    for a in expected["accounts"].as_array().unwrap() {
        let me = get_as(c, &format!("{url}/api/me"), a["token"].as_str().unwrap()).await;
        for field in ["name", "role"] {
            assert_eq!(me[field], a["me"][field], "{what}: /api/me of {}", a["me"]);
        }
    }
    let wrong = format!("kct_{}", "0".repeat(64));
    let revoked = expected["revoked"].as_array().unwrap().iter();
    for token in revoked
        .map(|r| r["token"].as_str().unwrap())
        .chain([&*wrong])
    {
        let r = c.get(format!("{url}/api/me")).bearer_auth(token);
        let status = r.send().await.unwrap().status();
        assert_eq!(status, 401, "{what}: a revoked or wrong token {token}");
    }
    let admin = admin_token(expected);
    let datasets = get_as(c, &format!("{url}/api/datasets"), admin).await;
    for (name, owner) in expected["owners"]["datasets"].as_object().unwrap() {
        let d = datasets
            .as_array()
            .unwrap()
            .iter()
            .find(|d| &d["name"] == name);
        assert_eq!(&d.unwrap()["owner"], owner, "{what}: the owner of {name}");
    }
    let jobs = get_as(c, &format!("{url}/api/jobs"), admin).await;
    for (seed, owner) in expected["owners"]["jobs"].as_object().unwrap() {
        let j = jobs
            .as_array()
            .unwrap()
            .iter()
            .find(|j| j["seed"].as_u64() == seed.parse().ok());
        assert_eq!(
            &j.unwrap()["owner"],
            owner,
            "{what}: the owner of job {seed}"
        );
    }
    audit_reads_back(c, url, expected, what).await;
}

/// Every entry of the old release's audit log, every field as it was served; the upgraded
/// server may have appended more.
async fn audit_reads_back(c: &reqwest::Client, url: &str, expected: &Value, what: &str) {
    let admin = admin_token(expected);
    let log = get_as(c, &format!("{url}/api/audit?limit=1000"), admin).await;
    let log = log.as_array().unwrap();
    let old = expected["audit"].as_array().unwrap();
    assert!(
        !old.is_empty() && log.len() >= old.len(),
        "{what}: the audit log"
    );
    for entry in old {
        let new = log.iter().find(|n| n["id"] == entry["id"]);
        let new = new.unwrap_or_else(|| panic!("{what}: audit entry {entry} is gone"));
        for (k, v) in entry.as_object().unwrap() {
            assert_eq!(&new[k], v, "{what}: audit entry {} {k}", entry["id"]);
        }
    }
}

fn job_matches(
    new: &Value,
    old: &Value,
    uid_of: &std::collections::HashMap<String, String>,
    what: &str,
) {
    let seed = &old["seed"];
    for field in [
        "owner",
        "status",
        "attempt",
        "cancel_requested",
        "created_at",
        "finished_at",
        "error",
    ] {
        if field == "owner" && old.get(field).is_none() {
            continue; // a release without accounts
        }
        assert_eq!(new[field], old[field], "{what}: job {seed} {field}");
    }
    let dataset = uid_of
        .get(&old["dataset_id"].to_string())
        .map(String::as_str);
    assert_eq!(
        new["dataset_id"].as_str(),
        dataset,
        "{what}: job {seed} names its dataset"
    );
    let mut request = old["request"].clone();
    request["dataset_id"] = new["dataset_id"].clone();
    assert_eq!(new["request"], request, "{what}: job {seed} request");
    // The result document: every field the old release stored, unchanged.
    match old["result"].as_object() {
        None => assert!(new["result"].is_null(), "{what}: job {seed} has no result"),
        Some(fields) => {
            for (k, v) in fields {
                assert_eq!(&new["result"][k], v, "{what}: job {seed} result.{k}");
            }
        }
    }
}

/// The newest migration of the upgraded SQLite file, and its integrity check.
async fn schema_of(db: &Path) -> (i64, String) {
    let pool = kincal::db::connect(&kincal::db::Location::File(db.to_owned()))
        .await
        .unwrap();
    let ok = kincal::db::integrity_check(&pool).await.unwrap().unwrap();
    pool.close().await;
    let checked = kincal::db::backup::check(db).await.unwrap();
    assert_eq!(checked.behind, 0, "every migration of this release applied");
    (checked.version, ok)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_earlier_release_s_database_reads_back_after_the_upgrade() {
    for (fixture, expected) in fixtures() {
        let what = fixture.file_name().unwrap().to_string_lossy().into_owned();
        let dir = tempfile::tempdir().unwrap();
        let db = copy_of(&fixture, dir.path());
        let mut args = serve_args(&expected);
        args.extend(["--workers", "1"]);
        let (srv, url) = start_server(&db, &args, false);
        reads_back(&url, &expected, &what).await;
        srv.stop();
        let (_, ok) = schema_of(&db).await;
        assert_eq!(ok, "ok", "{what}");
        // Opened again: nothing more to migrate, the same data.
        let (srv, url) = start_server(&db, &serve_args(&expected), false);
        reads_back(&url, &expected, &what).await;
        srv.stop();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_earlier_release_s_database_reads_back_from_postgresql_after_db_copy() {
    for (fixture, expected) in fixtures() {
        let Some(pg) = pg_database().await else {
            return;
        };
        let what = format!(
            "{} on PostgreSQL",
            fixture.file_name().unwrap().to_string_lossy()
        );
        let dir = tempfile::tempdir().unwrap();
        let db = copy_of(&fixture, dir.path());
        let out = Command::new(env!("CARGO_BIN_EXE_kincal"))
            .args(["db", "copy", "--from"])
            .arg(&db)
            .args(["--to", &pg])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{what}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let (srv, url) = start_server(Path::new(&pg), &serve_args(&expected), false);
        reads_back(&url, &expected, &what).await;
        srv.stop();
    }
}
