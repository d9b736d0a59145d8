//! Attacks on an exposed server: DNS rebinding against an open server on loopback, and one
//! client holding every connection slot with half-sent headers.

use crate::helpers::{csv_3d, spawn_app_with};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpSocket, TcpStream};

#[tokio::test]
async fn an_open_server_refuses_a_rebound_host_name_and_answers_its_own_names() {
    let app = spawn_app_with(|a| a.public_hosts = vec!["kincal.plant.example".into()]).await;
    let port = app.address.rsplit(':').next().unwrap().to_owned();
    let upload = |host: String| {
        app.client
            .post(app.url("/api/datasets"))
            .header("host", host.clone())
            .header("origin", format!("http://{host}"))
            .header("content-type", "text/csv")
            .body(csv_3d(20))
            .send()
    };
    let r = upload(format!("rebind.evil.example:{port}")).await.unwrap();
    assert_eq!(r.status(), 403);
    let e: serde_json::Value = r.json().await.unwrap();
    assert!(
        e["error"].as_str().unwrap().contains("--public-host"),
        "{e}"
    );
    let r = app
        .client
        .get(app.url("/api/datasets"))
        .header("host", "rebind.evil.example")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 403, "reads are refused too");
    // Nothing was stored.
    let listed: Vec<serde_json::Value> = app
        .client
        .get(app.url("/api/datasets"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert!(listed.is_empty());
    for host in [
        format!("localhost:{port}"),
        format!("127.0.0.1:{port}"),
        format!("kincal.plant.example:{port}"),
    ] {
        let r = upload(host.clone()).await.unwrap();
        assert_eq!(r.status(), 201, "{host}");
    }
}

#[tokio::test]
async fn a_server_with_accounts_needs_no_host_allowlist() {
    let app = spawn_app_with(|a| a.token = Some("boot-s3cret".into())).await;
    let r = app
        .client
        .get(app.url("/api/datasets"))
        .header("host", "kincal.behind-a-proxy.example")
        .bearer_auth("boot-s3cret")
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
}

/// Opens a connection from `local` and sends the start of a request, never its end.
async fn half_header(local: &str, server: std::net::SocketAddr) -> TcpStream {
    let sock = TcpSocket::new_v4().unwrap();
    sock.bind(format!("{local}:0").parse().unwrap()).unwrap();
    let mut tcp = sock.connect(server).await.unwrap();
    tcp.write_all(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
        .await
        .unwrap();
    tcp
}

/// Whether the server answered `tcp` with a 503 within `wait`.
async fn refused(tcp: &mut TcpStream, wait: Duration) -> bool {
    let mut buf = [0u8; 64];
    match tokio::time::timeout(wait, tcp.read(&mut buf)).await {
        Ok(Ok(n)) if n > 0 => String::from_utf8_lossy(&buf[..n]).contains(" 503 "),
        _ => false,
    }
}

#[tokio::test]
async fn one_client_with_slow_headers_holds_only_its_share_of_the_connections() {
    let app = spawn_app_with(|a| {
        a.max_connections = 20;
        a.max_connections_per_client = Some(5);
    })
    .await;
    let server: std::net::SocketAddr = app.address.trim_start_matches("http://").parse().unwrap();
    // The attacker (127.0.0.1) tries to take every slot.
    let mut held = Vec::new();
    for _ in 0..20 {
        held.push(half_header("127.0.0.1", server).await);
    }
    let mut n503 = 0;
    for tcp in &mut held {
        if refused(tcp, Duration::from_millis(300)).await {
            n503 += 1;
        }
    }
    assert_eq!(n503, 15, "all but the client's share of 5 are refused");
    // Another client (127.0.0.2, also loopback) is served at once.
    let sock = TcpSocket::new_v4().unwrap();
    sock.bind("127.0.0.2:0".parse().unwrap()).unwrap();
    let mut tcp = sock.connect(server).await.unwrap();
    tcp.write_all(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n")
        .await
        .unwrap();
    let mut answer = String::new();
    tokio::time::timeout(Duration::from_secs(5), tcp.read_to_string(&mut answer))
        .await
        .expect("answered in time")
        .unwrap();
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    drop(held);
}

#[tokio::test]
async fn an_upload_declaring_more_than_the_limit_gets_413_before_its_body_is_sent() {
    let app = spawn_app_with(|a| {
        a.upload_limit = 1 << 20;
        a.upload_timeout_secs = 120.0;
    })
    .await;
    let port: u16 = app.address.rsplit(':').next().unwrap().parse().unwrap();
    for ctype in ["text/csv", "multipart/form-data; boundary=x"] {
        let mut tcp = TcpStream::connect(("127.0.0.1", port)).await.unwrap();
        let head = format!(
            "POST /api/datasets HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: {ctype}\r\n\
             Content-Length: 5000000000\r\n\r\nq1,q2"
        );
        tcp.write_all(head.as_bytes()).await.unwrap();
        // Nothing more is sent: without the check the server would wait for the body until
        // the upload timeout (two minutes), far beyond this wait.
        let mut buf = vec![0u8; 4096];
        let n = tokio::time::timeout(Duration::from_secs(20), tcp.read(&mut buf))
            .await
            .expect("an answer before the body")
            .unwrap();
        let text = String::from_utf8_lossy(&buf[..n]);
        assert!(text.starts_with("HTTP/1.1 413"), "{ctype}: {text}");
        assert!(text.contains("--upload-limit"), "{text}");
    }
    assert_eq!(app.dataset_count().await, 0);
}

#[tokio::test]
async fn downloads_quote_formula_cells_and_names_lose_hidden_characters() {
    let app = spawn_app_with(|_| {}).await;
    // Labels a spreadsheet would run; the upload keeps them as sent.
    let mut csv = String::from("q1,q2,q3,q4,q5,q6,x,y,z,pose\n");
    for (i, line) in csv_3d(12).lines().skip(1).enumerate() {
        let label = match i % 4 {
            0 => "=HYPERLINK(\"http://evil.example\",\"x\")".to_owned(),
            1 => "+1+2".to_owned(),
            2 => "@SUM(A1)".to_owned(),
            _ => format!("p{i}"),
        };
        let label = if label.contains(',') {
            format!("\"{}\"", label.replace('"', "\"\""))
        } else {
            label
        };
        csv.push_str(&format!("{line},{label}\n"));
    }
    let name = "cell\u{202e}vsc.csv\u{1b}[2J";
    let r = app
        .client
        .post(app.url(&format!("/api/datasets?name={}", urlencode(name))))
        .header("content-type", "text/csv")
        .body(csv.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 201);
    let ds: serde_json::Value = r.json().await.unwrap();
    assert_eq!(ds["name"], "cellvsc.csv[2J");
    let id = ds["id"].as_str().unwrap();
    let r = app.get(&format!("/api/datasets/{id}/csv")).await;
    assert_eq!(r.status(), 200);
    let disposition = r.headers()["content-disposition"]
        .to_str()
        .unwrap()
        .to_owned();
    assert!(
        !disposition.contains("%E2%80%AE") && !disposition.contains("%1B"),
        "{disposition}"
    );
    let body = r.text().await.unwrap();
    let mut rows = csv::Reader::from_reader(body.as_bytes());
    let poses: Vec<String> = rows.records().map(|r| r.unwrap()[9].to_owned()).collect();
    assert_eq!(poses.len(), 12);
    for p in &poses {
        assert!(
            !p.starts_with(['=', '+', '-', '@']),
            "{p} would run in a spreadsheet"
        );
    }
    assert!(
        poses.contains(&"'=HYPERLINK(\"http://evil.example\",\"x\")".to_owned()),
        "{poses:?}"
    );
    assert!(poses.contains(&"'+1+2".to_owned()) && poses.contains(&"p3".to_owned()));
    // Negative numbers stay numbers.
    assert!(body.lines().skip(1).any(|l| l.contains(",-")), "{body}");
    // A NUL in a name is refused, nothing stored.
    let r = app
        .client
        .post(app.url("/api/datasets?name=a%00b"))
        .header("content-type", "text/csv")
        .body(csv)
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 422);
    assert!(r.text().await.unwrap().contains("NUL"));
    assert_eq!(app.dataset_count().await, 1);
}

fn urlencode(s: &str) -> String {
    s.bytes()
        .map(|b| {
            if b.is_ascii_alphanumeric() || b == b'.' {
                (b as char).to_string()
            } else {
                format!("%{b:02X}")
            }
        })
        .collect()
}
