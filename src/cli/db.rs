//! `kincal db`: moving a service's data between databases.

use crate::db::{self, Location};
use anyhow::{Result, bail};
use clap::Subcommand;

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
}

pub fn db_cmd(cmd: &DbCmd) -> Result<()> {
    match cmd {
        DbCmd::Copy { from, to } => super::db_arg::runtime()?.block_on(async {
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
        }),
    }
}
