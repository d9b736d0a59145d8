//! `kincal users` and `kincal audit`: accounts and the audit log, run on the server's machine
//! against its database file (they need no running server and no token).

use crate::accounts::{self, Role};
use crate::db;
use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};

/// The database a command works on (the same default and variable as `kincal serve`).
#[derive(Args, Debug, Clone)]
pub struct DbArg {
    /// The database: a SQLite file (created on first start) or a PostgreSQL URL
    /// (postgres://user:password@host:port/database; the database must exist, its tables are
    /// made on first start). Every node of one service names the same one.
    #[arg(long, env = "KINCAL_DB", default_value = "kincal.db")]
    pub db: crate::db::Location,
}

#[derive(Subcommand, Debug)]
pub enum UsersCmd {
    /// Add an account; its API token is printed once, as the last line of stdout.
    Add {
        name: String,
        /// viewer (reads), operator (also uploads, submits, cancels its own), admin (everything).
        #[arg(long, value_parser = parse_role)]
        role: Role,
        #[command(flatten)]
        db: DbArg,
    },
    /// List the accounts (active and revoked).
    List {
        #[arg(long)]
        json: bool,
        #[command(flatten)]
        db: DbArg,
    },
    /// Give an account a new token (printed as the last line); the old one stops working.
    Rotate {
        name: String,
        #[command(flatten)]
        db: DbArg,
    },
    /// Revoke an account: its token stops working (within a second on a live server).
    Revoke {
        name: String,
        #[command(flatten)]
        db: DbArg,
    },
}

fn parse_role(s: &str) -> Result<Role, String> {
    s.parse()
}

#[derive(Args, Debug)]
pub struct AuditArgs {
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

pub(super) fn runtime() -> Result<tokio::runtime::Runtime> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the runtime")
}

/// The actor a command on the server's machine is recorded as.
fn cli_actor() -> String {
    let user = std::env::var("USER")
        .or_else(|_| std::env::var("LOGNAME"))
        .unwrap_or_else(|_| "unknown".into());
    format!("cli:{user}")
}

async fn record(
    pool: &crate::db::Db,
    action: &str,
    name: &str,
    outcome: &str,
    detail: Option<String>,
) {
    let e = db::audit::Entry {
        actor: Some(cli_actor()),
        action: action.to_owned(),
        method: "CLI".into(),
        path: format!("kincal users {}", action.trim_start_matches("user.")),
        resource: Some(format!("user {name}")),
        status: 0,
        outcome: outcome.to_owned(),
        remote: Some("cli".into()),
        detail,
        ..Default::default()
    };
    if let Err(err) = db::audit::append(pool, &e).await {
        eprintln!("warning: could not append to the audit log: {err}");
    }
}

pub fn users_cmd(cmd: &UsersCmd) -> Result<()> {
    runtime()?.block_on(users(cmd))
}

async fn users(cmd: &UsersCmd) -> Result<()> {
    match cmd {
        UsersCmd::Add { name, role, db } => {
            let name = accounts::check_name(name).map_err(anyhow::Error::msg)?;
            let pool = db::connect(&db.db).await?;
            let token = accounts::new_token();
            let added = db::users::add(&pool, name, *role, &accounts::token_hash(&token)).await?;
            match added {
                db::users::Added::Yes(u) => {
                    record(
                        &pool,
                        "user.create",
                        &u.name,
                        "ok",
                        Some(format!("role {role}")),
                    )
                    .await;
                    pool.close().await;
                    eprintln!(
                        "added {} ({}); keep the token below, it is not shown again",
                        u.name, role
                    );
                    println!("{token}");
                    Ok(())
                }
                db::users::Added::Exists => {
                    record(
                        &pool,
                        "user.create",
                        name,
                        "rejected",
                        Some("exists".into()),
                    )
                    .await;
                    pool.close().await;
                    bail!(
                        "a user named '{name}' exists; `kincal users rotate {name}` issues a new token, `kincal users revoke {name}` removes it"
                    )
                }
            }
        }
        UsersCmd::List { json, db } => {
            let pool = db::connect(&db.db).await?;
            let users = db::users::list(&pool).await?;
            pool.close().await;
            if *json {
                let v: Vec<_> = users
                    .iter()
                    .map(|u| {
                        serde_json::json!({"name": u.name, "role": u.role, "created_at": u.created_at,
                            "rotated_at": u.rotated_at, "revoked_at": u.revoked_at})
                    })
                    .collect();
                println!("{}", serde_json::to_string_pretty(&v)?);
                return Ok(());
            }
            println!("{:<24} {:<9} {:<25} state", "name", "role", "created");
            for u in &users {
                let state = match (&u.revoked_at, &u.rotated_at) {
                    (Some(r), _) => format!("revoked {r}"),
                    (None, Some(r)) => format!("active, token rotated {r}"),
                    (None, None) => "active".into(),
                };
                println!("{:<24} {:<9} {:<25} {state}", u.name, u.role, u.created_at);
            }
            Ok(())
        }
        UsersCmd::Rotate { name, db } => {
            let pool = db::connect(&db.db).await?;
            let token = accounts::new_token();
            let done = db::users::rotate(&pool, name, &accounts::token_hash(&token)).await?;
            record(
                &pool,
                "user.rotate",
                name,
                if done { "ok" } else { "rejected" },
                None,
            )
            .await;
            pool.close().await;
            if !done {
                bail!("no active user named '{name}'");
            }
            eprintln!("new token for {name}; the old one no longer works");
            println!("{token}");
            Ok(())
        }
        UsersCmd::Revoke { name, db } => {
            let pool = db::connect(&db.db).await?;
            let out = db::users::revoke(&pool, name, true).await?;
            let ok = matches!(out, db::users::Revoked::Yes);
            record(
                &pool,
                "user.revoke",
                name,
                if ok { "ok" } else { "rejected" },
                None,
            )
            .await;
            pool.close().await;
            if !ok {
                bail!("no active user named '{name}'");
            }
            eprintln!("revoked {name}");
            Ok(())
        }
    }
}

pub fn audit_cmd(a: &AuditArgs) -> Result<()> {
    runtime()?.block_on(async {
        let filter = db::audit::Filter {
            actor: a.actor.clone(),
            action: a.action.clone(),
            outcome: db::audit::check_outcome(a.outcome.clone()).map_err(anyhow::Error::msg)?,
            since: db::audit::check_time("--since", a.since.clone()).map_err(anyhow::Error::msg)?,
            until: db::audit::check_time("--until", a.until.clone()).map_err(anyhow::Error::msg)?,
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
