//! Accounts: a name, a role and the hash of its current token.

use super::jobs::first;
use crate::accounts::Role;
use sqlx::SqlitePool;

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
pub async fn add(pool: &SqlitePool, name: &str, role: Role, hash: &[u8]) -> sqlx::Result<Added> {
    let row: Option<UserRow> = sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "INSERT INTO users (name, role, token_hash) VALUES (?1, ?2, ?3)
         ON CONFLICT (name) DO UPDATE SET role = ?2, token_hash = ?3, revoked_at = NULL,
             rotated_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')
         WHERE users.revoked_at IS NOT NULL
         RETURNING {COLUMNS}"
    )))
    .bind(name)
    .bind(role.as_str())
    .bind(hash)
    .fetch_all(pool)
    .await
    .map(first)?;
    Ok(row.map_or(Added::Exists, Added::Yes))
}

/// Every account, active and revoked, by name.
pub async fn list(pool: &SqlitePool) -> sqlx::Result<Vec<UserRow>> {
    sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {COLUMNS} FROM users ORDER BY name"
    )))
    .fetch_all(pool)
    .await
}

pub async fn get(pool: &SqlitePool, name: &str) -> sqlx::Result<Option<UserRow>> {
    sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {COLUMNS} FROM users WHERE name = ?"
    )))
    .bind(name.trim())
    .fetch_optional(pool)
    .await
}

/// The active account a token hash belongs to.
pub async fn by_token(pool: &SqlitePool, hash: &[u8]) -> sqlx::Result<Option<UserRow>> {
    sqlx::query_as(sqlx::AssertSqlSafe(format!(
        "SELECT {COLUMNS} FROM users WHERE token_hash = ? AND revoked_at IS NULL"
    )))
    .bind(hash)
    .fetch_optional(pool)
    .await
}

/// Whether any active account exists (accounts are on then).
pub async fn any_active(pool: &SqlitePool) -> sqlx::Result<bool> {
    sqlx::query_scalar("SELECT EXISTS (SELECT 1 FROM users WHERE revoked_at IS NULL)")
        .fetch_one(pool)
        .await
}

/// Replaces an active account's token; `false` if there is no such active account.
pub async fn rotate(pool: &SqlitePool, name: &str, hash: &[u8]) -> sqlx::Result<bool> {
    let done = sqlx::query(
        "UPDATE users SET token_hash = ?2, rotated_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now')
         WHERE name = ?1 AND revoked_at IS NULL",
    )
    .bind(name.trim())
    .bind(hash)
    .execute(pool)
    .await?;
    Ok(done.rows_affected() == 1)
}

pub enum Revoked {
    Yes,
    NotFound,
    /// The last active admin; revoking it would lock every admin out.
    LastAdmin,
}

/// Revokes an active account: its token stops working at once. The last active admin is kept
/// unless `allow_last_admin` (the CLI, which can always add another).
pub async fn revoke(
    pool: &SqlitePool,
    name: &str,
    allow_last_admin: bool,
) -> sqlx::Result<Revoked> {
    let done = sqlx::query(
        "UPDATE users SET revoked_at = strftime('%Y-%m-%dT%H:%M:%fZ', 'now'),
             token_hash = randomblob(32)
         WHERE name = ?1 AND revoked_at IS NULL
           AND (?2 OR role <> 'admin'
                OR (SELECT COUNT(*) FROM users WHERE role = 'admin' AND revoked_at IS NULL) > 1)",
    )
    .bind(name.trim())
    .bind(allow_last_admin)
    .execute(pool)
    .await?;
    if done.rows_affected() == 1 {
        return Ok(Revoked::Yes);
    }
    Ok(match get(pool, name).await? {
        Some(u) if u.revoked_at.is_none() => Revoked::LastAdmin,
        _ => Revoked::NotFound,
    })
}
