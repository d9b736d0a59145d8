//! The `--db` of the commands that open a server's database, and their runtime.

use anyhow::{Context, Result};
use clap::Args;

/// The database a command works on (the same default and variable as `kincal serve`).
#[derive(Args, Debug, Clone)]
pub struct DbArg {
    /// The database: a SQLite file (created on first start) or a PostgreSQL URL
    /// (postgres://user:password@host:port/database; the database must exist, its tables are
    /// made on first start). Every node of one service names the same one.
    #[arg(long, env = "KINCAL_DB", default_value = "kincal.db")]
    pub db: crate::db::Location,
}

pub(super) fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the runtime")
}
