//! `kincal db`: moving a service's data between databases, backing it up and restoring it.

use super::db_arg::DbArg;
use crate::db::{self, Location};
use anyhow::{Result, bail};
use clap::Subcommand;
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum DbCmd {
    /// Copy every row of a SQLite file into a new, empty PostgreSQL database (see the README,
    /// "Scaling out"). Stop the service first; the file is only read.
    Copy {
        /// The SQLite file the service used.
        #[arg(long)]
        from: Location,
        /// The PostgreSQL database (postgres://user:password@host:port/database); its tables
        /// are made if missing, and must hold no rows.
        #[arg(long)]
        to: Location,
    },
    /// Write a consistent copy of a SQLite database to a new file, while the service runs
    /// (its writes go on meanwhile); the copy is checked before it gets its name. An existing
    /// file is never replaced. PostgreSQL: use pg_dump (docs/operations/backups.md).
    Backup {
        /// The new backup file.
        #[arg(long)]
        to: PathBuf,
        #[command(flatten)]
        db: DbArg,
    },
    /// Replace a SQLite database with a backup, once the backup passed its integrity check
    /// and its migrations are this release's. Stop the service first: a database with a -wal
    /// or -shm file beside it (open in a process) is refused. PostgreSQL: use pg_restore.
    Restore {
        /// The backup file (from `kincal db backup`).
        #[arg(long)]
        from: PathBuf,
        /// The database file to restore to.
        #[arg(long)]
        to: Location,
        /// Replace a database that holds data.
        #[arg(long)]
        force: bool,
    },
}

pub fn db_cmd(cmd: &DbCmd) -> Result<()> {
    let rt = super::db_arg::runtime()?;
    match cmd {
        DbCmd::Copy { from, to } => rt.block_on(copy(from, to)),
        DbCmd::Backup { to, db } => rt.block_on(async {
            let Location::File(path) = &db.db else {
                bail!("--db is PostgreSQL: back it up with pg_dump (docs/operations/backups.md)");
            };
            let b = db::backup::backup(path, to).await?;
            println!(
                "backed up {} to {} ({} bytes, integrity ok)",
                path.display(),
                b.file.display(),
                b.bytes
            );
            Ok(())
        }),
        DbCmd::Restore { from, to, force } => rt.block_on(async {
            let Location::File(path) = to else {
                bail!("--to is PostgreSQL: restore a pg_dump with pg_restore (docs/operations/backups.md)");
            };
            let c = db::backup::restore(from, path, *force).await?;
            println!(
                "restored {} to {} (integrity ok, migration {}{})",
                from.display(),
                path.display(),
                c.version,
                match c.behind {
                    0 => String::new(),
                    n => format!("; the server applies this release's {n} newer at its start"),
                }
            );
            Ok(())
        }),
    }
}

async fn copy(from: &Location, to: &Location) -> Result<()> {
    let (Location::File(path), Location::Postgres(_)) = (from, to) else {
        bail!("--from takes a SQLite file and --to a postgres:// URL");
    };
    if !path.exists() {
        bail!("no SQLite file at {}", path.display());
    }
    let src = db::connect(from).await?;
    let dst = db::connect(to).await?;
    let counts = db::copy::sqlite_to_postgres(&src, &dst).await;
    src.close().await;
    dst.close().await;
    let counts = counts?;
    for (table, n) in &counts {
        println!("{table:<18} {n:>8} rows");
    }
    println!("copied {from} to {to}");
    Ok(())
}
