//! `kincal audit`: the audit log of a server's database, newest first.

use super::db_arg::{DbArg, runtime};
use crate::db;
use anyhow::Result;
use clap::Args;

#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct AuditArgs {
    #[command(subcommand)]
    pub command: Option<super::audit_archive::AuditCmd>,
    /// Only this actor's entries.
    #[arg(long)]
    pub actor: Option<String>,
    /// Only this action (job.create), or every action on a kind (job).
    #[arg(long)]
    pub action: Option<String>,
    /// ok, refused, rejected or error.
    #[arg(long)]
    pub outcome: Option<String>,
    /// Entries at or after this UTC time (2026-12-13 or 2026-12-13T08:00).
    #[arg(long)]
    pub since: Option<String>,
    /// Entries before this UTC time.
    #[arg(long)]
    pub until: Option<String>,
    /// Most entries shown, newest first.
    #[arg(long, default_value_t = 100)]
    pub limit: i64,
    /// One JSON object per line instead of a table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub db: DbArg,
}

pub fn audit_cmd(a: &AuditArgs) -> Result<()> {
    if let Some(cmd) = &a.command {
        return super::audit_archive::run(cmd);
    }
    runtime()?.block_on(async {
        let filter = db::audit::Filter {
            actor: a.actor.clone(),
            action: a.action.clone(),
            outcome: db::audit::check_outcome(a.outcome.clone())?,
            since: db::audit::check_time("--since", a.since.clone())?,
            until: db::audit::check_time("--until", a.until.clone())?,
            before: None,
        };
        let pool = db::connect(&a.db.db).await?;
        let rows = db::audit::list(&pool, &filter, a.limit.max(1)).await?;
        pool.close().await;
        if a.json {
            for e in &rows {
                println!("{}", serde_json::to_string(e)?);
            }
            return Ok(());
        }
        println!(
            "{:<24} {:<16} {:<9} {:<16} {:<20} {:>6} {:<8} {:<21} detail",
            "at", "actor", "role", "action", "resource", "status", "outcome", "from"
        );
        // Entries are stored escaped (db::audit::append), but not those an earlier release wrote.
        let show = |s: &str| db::audit::printable(s, usize::MAX);
        let opt = |s: &Option<String>, none: &str| show(s.as_deref().unwrap_or(none));
        for e in &rows {
            println!(
                "{:<24} {:<16} {:<9} {:<16} {:<20} {:>6} {:<8} {:<21} {}",
                show(&e.at),
                opt(&e.actor, "-"),
                opt(&e.role, "-"),
                show(&e.action),
                opt(&e.resource, "-"),
                e.status,
                show(&e.outcome),
                opt(&e.remote, "-"),
                opt(&e.detail, "")
            );
        }
        Ok(())
    })
}
