//! Accounts: a name, a role and the hash of its current token.

use super::dialect::begin_checked_write;
use super::{Db, first, with_pool};
use crate::accounts::Role;

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct UserRow {
    pub name: String,
    pub role: String,
    pub created_at: String,
    pub rotated_at: Option<String>,
    pub revoked_at: Option<String>,
}

impl UserRow {
    pub fn role(&self) -> Role {
        self.role.parse().unwrap_or(Role::Viewer)
    }
}

const COLUMNS: &str = "name, role, created_at, rotated_at, revoked_at";

pub enum Added {
    /// A new account, or a revoked one reactivated with a new role and token.
    Yes(UserRow),
    /// An active account of that name (any case) exists.
    Exists,
}

/// Adds an account with the hash of its first token. A revoked account of the same name comes
/// back with the new role and token (its past stays in the audit log under that name).
pub async fn add(db: &Db, name: &str, role: Role, hash: &[u8]) -> sqlx::Result<Added> {
    let target = db.dialect().user_name_conflict();
    let sql = db.sql(&format!(
        "INSERT INTO users (name, role, token_hash) VALUES ($1, $2, $3)
         ON CONFLICT {target} DO UPDATE SET role = $2, token_hash = $3, revoked_at = NULL,
             rotated_at = {{NOW}}
         WHERE users.revoked_at IS NOT NULL
         RETURNING {COLUMNS}"
    ));
    let row: Option<UserRow> = with_pool!(db, p => sqlx::query_as(sql)
        .bind(name)
        .bind(role.as_str())
        .bind(hash)
        .fetch_all(p)
        .await
        .map(first))?;
    Ok(row.map_or(Added::Exists, Added::Yes))
}

/// Every account, active and revoked, by name.
pub async fn list(db: &Db) -> sqlx::Result<Vec<UserRow>> {
    let sql = format!("SELECT {COLUMNS} FROM users ORDER BY lower(name)");
    with_pool!(db, p => sqlx::query_as(sqlx::AssertSqlSafe(sql))
        .fetch_all(p)
        .await)
}

pub async fn get(db: &Db, name: &str) -> sqlx::Result<Option<UserRow>> {
    let sql = format!("SELECT {COLUMNS} FROM users WHERE lower(name) = lower($1)");
    with_pool!(db, p => sqlx::query_as(sqlx::AssertSqlSafe(sql))
        .bind(name.trim())
        .fetch_optional(p)
        .await)
}

/// The active account a token hash belongs to.
pub async fn by_token(db: &Db, hash: &[u8]) -> sqlx::Result<Option<UserRow>> {
    let sql = format!("SELECT {COLUMNS} FROM users WHERE token_hash = $1 AND revoked_at IS NULL");
    with_pool!(db, p => sqlx::query_as(sqlx::AssertSqlSafe(sql))
        .bind(hash)
        .fetch_optional(p)
        .await)
}

/// Whether any active account exists (accounts are on then).
pub async fn any_active(db: &Db) -> sqlx::Result<bool> {
    with_pool!(db, p => sqlx::query_scalar(
        "SELECT EXISTS (SELECT 1 FROM users WHERE revoked_at IS NULL)",
    )
    .fetch_one(p)
    .await)
}

/// Replaces an active account's token; `false` if there is no such active account.
pub async fn rotate(db: &Db, name: &str, hash: &[u8]) -> sqlx::Result<bool> {
    let sql = db.sql(
        "UPDATE users SET token_hash = $2, rotated_at = {NOW}
         WHERE lower(name) = lower($1) AND revoked_at IS NULL",
    );
    let done = with_pool!(db, p => sqlx::query(sql)
        .bind(name.trim())
        .bind(hash)
        .execute(p)
        .await
        .map(|d| d.rows_affected()))?;
    Ok(done == 1)
}

pub enum Revoked {
    Yes,
    NotFound,
    /// The last active admin; revoking it would lock every admin out.
    LastAdmin,
}

/// Revokes an active account: its token stops working at once. The last active admin is kept
/// unless `allow_last_admin` (the CLI, which can always add another).
pub async fn revoke(db: &Db, name: &str, allow_last_admin: bool) -> sqlx::Result<Revoked> {
    // The old hash is replaced by random bytes no token hashes to (and the column stays unique).
    let filler: [u8; 32] = rand::random();
    let sql = db.sql(
        "UPDATE users SET revoked_at = {NOW}, token_hash = $3
         WHERE lower(name) = lower($1) AND revoked_at IS NULL
           AND ($2 OR role <> 'admin'
                OR (SELECT COUNT(*) FROM users WHERE role = 'admin' AND revoked_at IS NULL) > 1)",
    );
    // Under the quota lock on PostgreSQL: two admins revoking each other at once must not both
    // see another admin left (SQLite has one writer at a time).
    let done: u64 = with_pool!(db, p => {
        let mut tx = begin_checked_write(db.dialect(), p).await?;
        let done = sqlx::query(sql)
            .bind(name.trim())
            .bind(allow_last_admin)
            .bind(&filler[..])
            .execute(&mut *tx)
            .await?
            .rows_affected();
        tx.commit().await?;
        done
    });
    if done == 1 {
        return Ok(Revoked::Yes);
    }
    Ok(match get(db, name).await? {
        Some(u) if u.revoked_at.is_none() => Revoked::LastAdmin,
        _ => Revoked::NotFound,
    })
}
