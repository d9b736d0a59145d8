use sqlx::SqlitePool;

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct RobotRow {
    pub name: String,
    pub spec: String,
    pub created_at: String,
}

/// Saves a robot; `false` if one of that name (any case) exists.
pub async fn insert(pool: &SqlitePool, name: &str, spec_json: &str) -> sqlx::Result<bool> {
    let done = sqlx::query("INSERT INTO robots (name, spec) VALUES (?, ?) ON CONFLICT DO NOTHING")
        .bind(name)
        .bind(spec_json)
        .execute(pool)
        .await?;
    Ok(done.rows_affected() == 1)
}

pub async fn list(pool: &SqlitePool) -> sqlx::Result<Vec<RobotRow>> {
    sqlx::query_as("SELECT name, spec, created_at FROM robots ORDER BY name")
        .fetch_all(pool)
        .await
}

/// Finds a saved robot, ignoring letter case.
pub async fn get(pool: &SqlitePool, name: &str) -> sqlx::Result<Option<RobotRow>> {
    sqlx::query_as("SELECT name, spec, created_at FROM robots WHERE name = ?")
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

/// One page of saved robots by name: at most `limit` named after `after`.
pub async fn list_page(
    pool: &SqlitePool,
    after: Option<&str>,
    limit: i64,
) -> sqlx::Result<Vec<RobotRow>> {
    sqlx::query_as(
        "SELECT name, spec, created_at FROM robots WHERE (?1 IS NULL OR name > ?1)
         ORDER BY name LIMIT ?2",
    )
    .bind(after)
    .bind(limit)
    .fetch_all(pool)
    .await
}
