use super::{Db, with_pool};

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct RobotRow {
    pub name: String,
    pub spec: String,
    pub created_at: String,
    /// Who saved it (NULL: accounts were off).
    pub owner: Option<String>,
}

/// Saves a robot; `false` if one of that name (any case) exists.
pub async fn insert(
    db: &Db,
    name: &str,
    spec_json: &str,
    owner: Option<&str>,
) -> sqlx::Result<bool> {
    let done = with_pool!(db, p => sqlx::query(
        "INSERT INTO robots (name, spec, owner) VALUES ($1, $2, $3) ON CONFLICT DO NOTHING",
    )
    .bind(name)
    .bind(spec_json)
    .bind(owner)
    .execute(p)
    .await
    .map(|d| d.rows_affected()))?;
    Ok(done == 1)
}

pub async fn list(db: &Db) -> sqlx::Result<Vec<RobotRow>> {
    with_pool!(db, p => sqlx::query_as(
        "SELECT name, spec, created_at, owner FROM robots ORDER BY lower(name)",
    )
    .fetch_all(p)
    .await)
}

/// Finds a saved robot, ignoring letter case.
pub async fn get(db: &Db, name: &str) -> sqlx::Result<Option<RobotRow>> {
    with_pool!(db, p => sqlx::query_as(
        "SELECT name, spec, created_at, owner FROM robots WHERE lower(name) = lower($1)",
    )
    .bind(name.trim())
    .fetch_optional(p)
    .await)
}

pub async fn delete(db: &Db, name: &str) -> sqlx::Result<bool> {
    let done = with_pool!(db, p => sqlx::query("DELETE FROM robots WHERE lower(name) = lower($1)")
        .bind(name.trim())
        .execute(p)
        .await
        .map(|d| d.rows_affected()))?;
    Ok(done == 1)
}

/// One page of saved robots by name: at most `limit` named after `after`, only `owner`'s
/// when given.
pub async fn list_page(
    db: &Db,
    owner: Option<&str>,
    after: Option<&str>,
    limit: i64,
) -> sqlx::Result<Vec<RobotRow>> {
    with_pool!(db, p => sqlx::query_as(
        "SELECT name, spec, created_at, owner FROM robots
         WHERE ($1 IS NULL OR lower(name) > lower($1))
           AND ($3 IS NULL OR lower(owner) = lower($3))
         ORDER BY lower(name) LIMIT $2",
    )
    .bind(after)
    .bind(limit)
    .bind(owner)
    .fetch_all(p)
    .await)
}
