//! `kincal users`: the accounts of a server's database, run on its machine (the server need not
//! run). Every change is written to the audit log as the command line's.

use super::db_arg::{DbArg, runtime};
use crate::accounts::{self, Role};
use crate::db;
use anyhow::{Result, bail};
use clap::Subcommand;

#[derive(Subcommand, Debug)]
pub enum UsersCmd {
    /// Add an account; its API token is printed once, as the last line of stdout.
    Add {
        name: String,
        /// viewer (reads), operator (also uploads, submits, cancels its own), admin (everything).
        #[arg(long)]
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

/// The actor a command on the server's machine is recorded as.
pub(super) fn cli_actor() -> String {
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
        UsersCmd::Add { name, role, db } => add(name, *role, &db.db).await,
        UsersCmd::List { json, db } => list(*json, &db.db).await,
        UsersCmd::Rotate { name, db } => rotate(name, &db.db).await,
        UsersCmd::Revoke { name, db } => revoke(name, &db.db).await,
    }
}

async fn add(name: &str, role: Role, at: &db::Location) -> Result<()> {
    let name = accounts::check_name(name)?;
    let pool = db::connect(at).await?;
    let token = accounts::new_token();
    let added = db::users::add(&pool, name, role, &accounts::token_hash(&token)).await?;
    match added {
        db::users::Added::Yes(u) => {
            let detail = Some(format!("role {role}"));
            record(&pool, "user.create", &u.name, "ok", detail).await;
            pool.close().await;
            eprintln!(
                "added {} ({}); keep the token below, it is not shown again",
                u.name, role
            );
            println!("{token}");
            Ok(())
        }
        db::users::Added::Exists => {
            let detail = Some("exists".into());
            record(&pool, "user.create", name, "rejected", detail).await;
            pool.close().await;
            bail!(
                "a user named '{name}' exists; `kincal users rotate {name}` issues a new token, `kincal users revoke {name}` removes it"
            )
        }
    }
}

async fn list(json: bool, at: &db::Location) -> Result<()> {
    let pool = db::connect(at).await?;
    let users = db::users::list(&pool).await?;
    pool.close().await;
    if json {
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

async fn rotate(name: &str, at: &db::Location) -> Result<()> {
    let pool = db::connect(at).await?;
    let token = accounts::new_token();
    let done = db::users::rotate(&pool, name, &accounts::token_hash(&token)).await?;
    let outcome = if done { "ok" } else { "rejected" };
    record(&pool, "user.rotate", name, outcome, None).await;
    pool.close().await;
    if !done {
        bail!("no active user named '{name}'");
    }
    eprintln!("new token for {name}; the old one no longer works");
    println!("{token}");
    Ok(())
}

async fn revoke(name: &str, at: &db::Location) -> Result<()> {
    let pool = db::connect(at).await?;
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
