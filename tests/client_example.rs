//! `examples/client.py`, the typed standard-library client, against a live server with accounts:
//! upload, submit, poll, URDF.

mod server;

use std::process::Command;

#[test]
fn the_python_client_uploads_submits_polls_and_downloads_the_urdf() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("k.db");
    let token = Command::new(env!("CARGO_BIN_EXE_kincal"))
        .args(["users", "add", "ci", "--role", "operator", "--db"])
        .arg(&db)
        .output()
        .unwrap();
    assert!(token.status.success());
    let token = String::from_utf8(token.stdout).unwrap();
    let token = token.lines().last().unwrap().to_owned();
    let (srv, url) = server::start_server(&db, &[], false);
    let csv = dir.path().join("cal.csv");
    std::fs::write(&csv, server::csv_3d(40, 3)).unwrap();
    let urdf = dir.path().join("out.urdf");
    let run = |token: &str| {
        Command::new("python3")
            .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/client.py"))
            .args([
                "--url", &url, "--robot", "HP20D", "--model", "dh-", "--data",
            ])
            .arg(&csv)
            .arg("--urdf")
            .arg(&urdf)
            .env("KINCAL_TOKEN", token)
            .output()
            .expect("python3 runs (scripts/test installs it when missing)")
    };
    let out = run(&token);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let refused = run("kct_wrong");
    srv.stop();
    assert!(out.status.success(), "{stdout}\n{stderr}");
    // "dataset <uuid>: 3d, 40 points, 6 joints"
    let line = stdout.lines().next().unwrap_or_default();
    let (id, rest) = line
        .strip_prefix("dataset ")
        .and_then(|l| l.split_once(": "))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(uuid::Uuid::parse_str(id).is_ok(), "{stdout}");
    assert_eq!(rest, "3d, 40 points, 6 joints", "{stdout}");
    assert!(stdout.contains("succeeded, rms"), "{stdout}");
    let text = std::fs::read_to_string(&urdf).unwrap();
    assert!(text.contains("<robot name=\"HP20D_calibrated\">"), "{text}");
    // A wrong token: exit 1 with the server's message.
    assert_eq!(refused.status.code(), Some(1));
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("401") && err.contains("token"), "{err}");
}
