//! Builds and runs the service: database, worker, router, graceful shutdown.

use crate::config::{ServeArgs, WorkerArgs};
use crate::http::middleware::peers::{BurstLog, PeerShare};
use crate::http::{self, AppState};
use crate::worker::{Queue, Worker};
use hyper_util::rt::TokioIo;
use hyper_util::service::TowerToHyperService;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::{Semaphore, watch};

pub struct Application {
    port: u16,
    listener: TcpListener,
    router: axum::Router,
    state: AppState,
    worker: Worker,
}

impl Application {
    /// Opens the database, recovers orphaned jobs, starts the worker and binds the listener.
    pub async fn build(args: ServeArgs) -> anyhow::Result<Self> {
        let pool = crate::db::connect(&args.db).await?;
        let queue = Arc::new(Queue::default());
        let worker = Worker::start(pool.clone(), queue.clone(), &args).await?;
        let compute = Arc::new(http::compute::Compute::new(args.sync_compute_slots()));
        let args_auth_limit = args.auth_failures_per_minute;
        let state = AppState {
            pool,
            config: Arc::new(args),
            queue,
            job_views: Default::default(),
            compute,
            auth: Default::default(),
            http_stats: Default::default(),
            auth_limit: Arc::new(http::middleware::auth_limit::AuthLimiter::new(
                args_auth_limit,
            )),
        };
        let router = http::app(state.clone())?;
        let listener = TcpListener::bind(state.config.addr).await?;
        let port = listener.local_addr()?.port();
        Ok(Application {
            port,
            listener,
            router,
            state,
            worker,
        })
    }

    pub fn port(&self) -> u16 {
        self.port
    }

    pub fn pool(&self) -> crate::db::Db {
        self.state.pool.clone()
    }

    /// Serves until SIGTERM or Ctrl-C, then stops the worker (running jobs go back to the queue).
    pub async fn run_until_stopped(self) -> anyhow::Result<()> {
        let addr = self.listener.local_addr()?;
        tracing::info!(%addr, "listening");
        let limits = ConnLimits {
            header_read_timeout: self.state.config.header_read_timeout(),
            max_connections: self.state.config.max_connections.max(1),
            per_client: self.state.config.connections_per_client(),
        };
        serve_connections(self.listener, self.router, limits, shutdown_signal()).await;
        tracing::info!("shutting down");
        self.worker.stop().await;
        self.state.pool.close().await;
        Ok(())
    }
}

/// What the accept loop enforces on every connection.
struct ConnLimits {
    header_read_timeout: Duration,
    max_connections: usize,
    /// Of those, the most one client address may hold (0: no cap).
    per_client: usize,
}

/// The accept loop (axum::serve has no header-read timer and no connection cap): HTTP/1.1 with
/// hyper's header-read timeout, at most `max_connections` at once and `per_client` from one
/// address (one more gets a 503 and is closed; refusals are logged once per burst), and a
/// graceful drain once `stop` resolves.
async fn serve_connections(
    listener: TcpListener,
    router: axum::Router,
    limits: ConnLimits,
    stop: impl std::future::Future<Output = ()>,
) {
    let slots = Arc::new(Semaphore::new(limits.max_connections));
    let share = PeerShare::new(limits.per_client);
    let full_log = BurstLog::new("connection cap reached", REFUSAL_LOG_WINDOW);
    let share_log = BurstLog::new(
        "a client holds its share of the connections",
        REFUSAL_LOG_WINDOW,
    );
    let mut builder = hyper::server::conn::http1::Builder::new();
    builder
        .timer(hyper_util::rt::TokioTimer::new())
        .header_read_timeout(limits.header_read_timeout)
        .keep_alive(true);
    let builder = Arc::new(builder);
    let (stop_tx, stop_rx) = watch::channel(false);
    let mut stop = std::pin::pin!(stop);
    loop {
        let (tcp, peer) = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok(a) => a,
                Err(e) => {
                    // EMFILE and friends: back off instead of spinning.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = &mut stop => break,
        };
        // No Nagle: a response written in pieces (headers, then a file or a large body) must
        // not wait for the client's delayed ACK (a 40 ms stall per such response otherwise).
        if let Err(e) = tcp.set_nodelay(true) {
            tracing::debug!(error = %e, "could not set TCP_NODELAY");
        }
        let Some(peer_slot) = share.take(peer.ip()) else {
            share_log.refused(peer.ip(), std::time::Instant::now());
            tokio::spawn(refuse(tcp));
            continue;
        };
        let Ok(permit) = slots.clone().try_acquire_owned() else {
            full_log.refused(peer.ip(), std::time::Instant::now());
            tokio::spawn(refuse(tcp));
            continue;
        };
        let hold = (permit, peer_slot);
        let conn = serve_one(
            builder.clone(),
            router.clone(),
            tcp,
            peer,
            stop_rx.clone(),
            hold,
        );
        tokio::spawn(conn);
    }
    drop(listener);
    let _ = stop_tx.send(true);
    // Every connection hands its slot back when it ends: holding all of them means drained.
    let all = u32::try_from(limits.max_connections).unwrap_or(u32::MAX);
    let drained = tokio::time::timeout(DRAIN, slots.acquire_many(all)).await;
    if drained.is_err() {
        tracing::warn!("connections still open after {DRAIN:?}; stopping anyway");
    }
}

/// Serves one accepted connection until it ends, or drains it once `stop` turns true; `hold`
/// (its slots) is given back when it ends.
async fn serve_one<H: Send>(
    builder: Arc<hyper::server::conn::http1::Builder>,
    router: axum::Router,
    tcp: tokio::net::TcpStream,
    peer: std::net::SocketAddr,
    mut stop: watch::Receiver<bool>,
    hold: H,
) {
    // The peer address, for the audit log's "from where".
    let with_peer = tower::ServiceExt::map_request(
        router,
        move |mut req: hyper::Request<hyper::body::Incoming>| {
            req.extensions_mut()
                .insert(axum::extract::ConnectInfo(peer));
            req
        },
    );
    let service = TowerToHyperService::new(with_peer);
    let conn = builder.serve_connection(TokioIo::new(tcp), service);
    let mut conn = std::pin::pin!(conn);
    tokio::select! {
        r = conn.as_mut() => {
            if let Err(e) = r {
                tracing::debug!(%peer, error = %e, "connection ended");
            }
            drop(hold);
            return;
        }
        _ = stop.wait_for(|s| *s) => {}
    }
    conn.as_mut().graceful_shutdown();
    let _ = conn.await;
    drop(hold);
}

/// At most one log line per this long for each kind of refused connection.
const REFUSAL_LOG_WINDOW: Duration = Duration::from_secs(10);

/// How long a shutdown waits for open requests to finish.
const DRAIN: Duration = Duration::from_secs(60);

/// The entry point of `kincal worker`: claims and runs jobs until SIGTERM or Ctrl-C, then hands
/// its running jobs back to the queue (their attempt is given back) and exits.
pub async fn work(args: WorkerArgs) -> anyhow::Result<()> {
    let serve = args.serve_args();
    let pool = crate::db::connect(&serve.db).await?;
    let worker = Worker::start(pool.clone(), Arc::new(Queue::default()), &serve).await?;
    // Scripts (and the tests) wait for this line.
    println!(
        "worker running {} jobs at once on {}",
        serve.worker_count(),
        serve.db
    );
    shutdown_signal().await;
    tracing::info!("stopping: running jobs go back to the queue");
    worker.stop().await;
    pool.close().await;
    Ok(())
}

/// Answers a connection over the cap with a 503 and closes it.
async fn refuse(mut tcp: tokio::net::TcpStream) {
    use tokio::io::AsyncWriteExt;
    let body = r#"{"error":"too many connections to this server; retry shortly"}"#;
    let resp = format!(
        "HTTP/1.1 503 Service Unavailable\r\ncontent-type: application/json\r\nretry-after: 1\r\nconnection: close\r\n{}content-length: {}\r\n\r\n{body}",
        crate::http::middleware::protect::RAW_HEADERS,
        body.len()
    );
    let write = async {
        tcp.write_all(resp.as_bytes()).await?;
        tcp.shutdown().await
    };
    let _ = tokio::time::timeout(Duration::from_secs(1), write).await;
}

/// Refuses to expose an unprotected server: a non-loopback address needs an account or a
/// token, unless `--insecure-open` says the network is trusted.
pub fn check_exposure(args: &ServeArgs, has_accounts: bool) -> anyhow::Result<()> {
    let open = !has_accounts && args.token.as_deref().is_none_or(|t| t.trim().is_empty());
    if !open || args.addr.ip().is_loopback() {
        return Ok(());
    }
    if args.insecure_open {
        tracing::warn!(addr = %args.addr, "listening on a non-loopback address with no account and no token (--insecure-open): anyone who can reach the port can change calibrations");
        return Ok(());
    }
    anyhow::bail!(
        "refusing to listen on {} with no account and no token: anyone who can reach that port could read, upload, submit and delete calibrations. Create the first admin with `kincal users add NAME --role admin --db {}` (it prints the admin's token), or give a bootstrap token (--token or KINCAL_TOKEN), or listen on a loopback address (--addr 127.0.0.1:8080), or pass --insecure-open (KINCAL_INSECURE_OPEN=true) on a trusted, isolated network",
        args.addr,
        args.db
    )
}

/// The entry point of `kincal serve`.
pub async fn serve(args: ServeArgs) -> anyhow::Result<()> {
    // A database that does not exist yet has no account (and is not created by a refusal).
    let has_accounts = args.db.exists() && {
        let pool = crate::db::connect(&args.db).await?;
        let has = crate::db::users::any_active(&pool).await?;
        pool.close().await;
        has
    };
    check_exposure(&args, has_accounts)?;
    let app = Application::build(args).await?;
    let addr = app.listener.local_addr()?;
    // Scripts (and the crash test) read the port from this line.
    println!("listening on http://{addr}");
    app.run_until_stopped().await
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}
