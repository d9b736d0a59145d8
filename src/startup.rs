//! Builds and runs the service: database, worker, router, graceful shutdown.

use crate::config::ServeArgs;
use crate::http::{self, AppState};
use crate::worker::{Queue, Worker};
use std::sync::Arc;
use tokio::net::TcpListener;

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
        let state = AppState {
            pool,
            config: Arc::new(args),
            queue,
            job_views: Default::default(),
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

    pub fn pool(&self) -> sqlx::SqlitePool {
        self.state.pool.clone()
    }

    /// Serves until SIGTERM or Ctrl-C, then stops the worker (running jobs go back to the queue).
    pub async fn run_until_stopped(self) -> anyhow::Result<()> {
        let addr = self.listener.local_addr()?;
        tracing::info!(%addr, "listening");
        use axum::serve::ListenerExt;
        // No Nagle: a response written in pieces (headers, then a file or a large body) must
        // not wait for the client's delayed ACK (a 40 ms stall per such response otherwise).
        let listener = self.listener.tap_io(|tcp| {
            if let Err(e) = tcp.set_nodelay(true) {
                tracing::debug!(error = %e, "could not set TCP_NODELAY");
            }
        });
        axum::serve(listener, self.router)
            .with_graceful_shutdown(shutdown_signal())
            .await?;
        tracing::info!("shutting down");
        self.worker.stop().await;
        self.state.pool.close().await;
        Ok(())
    }
}

/// The entry point of `kincal serve`.
pub async fn serve(args: ServeArgs) -> anyhow::Result<()> {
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
