//! `kincal audit archive`: moves the audit entries before a date to a JSON-lines file, on the
//! server's machine (like `kincal users`, it needs the database, which is the admin's).

use super::db_arg::{DbArg, runtime};
use crate::db;
use anyhow::{Result, anyhow};
use clap::Subcommand;
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum AuditCmd {
    /// Write the entries before --before to a new JSON-lines file (one entry per line, as
    /// `kincal audit --json` prints them) and remove them from the log, in one transaction;
    /// the log keeps a record of the archive (who, when, how many, up to which date, the
    /// file). The only way entries leave the log. Runs beside a live server.
    Archive {
        /// Entries before this UTC time go (2026-01-01: everything before that day); it may
        /// not be in the future.
        #[arg(long)]
        before: String,
        /// The new file (never replaced: an existing one is refused).
        #[arg(long)]
        to: PathBuf,
        #[command(flatten)]
        db: DbArg,
    },
}

pub fn run(cmd: &AuditCmd) -> Result<()> {
    let AuditCmd::Archive { before, to, db } = cmd;
    let before = db::audit::check_time("--before", Some(before.clone()))?
        .ok_or_else(|| anyhow!("--before: give a date such as 2026-01-01"))?;
    runtime()?.block_on(async {
        let pool = db::connect(&db.db).await?;
        let by = db::archive::Archivist {
            actor: super::users::cli_actor(),
            path: format!(
                "kincal audit archive --before {before} --to {}",
                to.display()
            ),
            remote: "cli".into(),
        };
        let done = db::archive::archive(&pool, &before, to, &by).await;
        pool.close().await;
        match done? {
            Some(a) => println!(
                "archived {} entries before {before} to {}",
                a.entries,
                a.file.display()
            ),
            None => println!("no entries before {before}; nothing written"),
        }
        Ok(())
    })
}
