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
