use sqlx::SqlitePool;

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
    pool: &SqlitePool,
    name: &str,
    spec_json: &str,
    owner: Option<&str>,
) -> sqlx::Result<bool> {
    let done = sqlx::query(
        "INSERT INTO robots (name, spec, owner) VALUES (?, ?, ?) ON CONFLICT DO NOTHING",
    )
    .bind(name)
    .bind(spec_json)
    .bind(owner)
    .execute(pool)
    .await?;
    Ok(done.rows_affected() == 1)
}

pub async fn list(pool: &SqlitePool) -> sqlx::Result<Vec<RobotRow>> {
    sqlx::query_as("SELECT name, spec, created_at, owner FROM robots ORDER BY name")
        .fetch_all(pool)
        .await
}

/// Finds a saved robot, ignoring letter case.
pub async fn get(pool: &SqlitePool, name: &str) -> sqlx::Result<Option<RobotRow>> {
    sqlx::query_as("SELECT name, spec, created_at, owner FROM robots WHERE name = ?")
        .bind(name.trim())
        .fetch_optional(pool)
        .await
}

pub async fn delete(pool: &SqlitePool, name: &str) -> sqlx::Result<bool> {
    let done = sqlx::query("DELETE FROM robots WHERE name = ?")
        .bind(name.trim())
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

/// One page of saved robots by name: at most `limit` named after `after`, only `owner`'s
/// when given.
pub async fn list_page(
    pool: &SqlitePool,
    owner: Option<&str>,
    after: Option<&str>,
    limit: i64,
) -> sqlx::Result<Vec<RobotRow>> {
    sqlx::query_as(
        "SELECT name, spec, created_at, owner FROM robots WHERE (?1 IS NULL OR name > ?1)
           AND (?3 IS NULL OR owner = ?3 COLLATE NOCASE)
         ORDER BY name LIMIT ?2",
    )
    .bind(after)
    .bind(limit)
    .bind(owner)
    .fetch_all(pool)
    .await
}
