use sqlx::SqlitePool;

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct DatasetRow {
    pub id: i64,
    pub name: String,
    pub kind: String,
    pub points: i64,
    pub joints: i64,
    pub created_at: String,
}

pub struct NewDataset<'a> {
    pub name: &'a str,
    pub kind: &'a str,
    pub points: i64,
    pub joints: i64,
    pub csv: &'a [u8],
}

pub async fn insert(pool: &SqlitePool, d: NewDataset<'_>) -> sqlx::Result<DatasetRow> {
    sqlx::query_as(
        "INSERT INTO datasets (name, kind, points, joints, csv) VALUES (?, ?, ?, ?, ?)
         RETURNING id, name, kind, points, joints, created_at",
    )
    .bind(d.name)
    .bind(d.kind)
    .bind(d.points)
    .bind(d.joints)
    .bind(d.csv)
    .fetch_one(pool)
    .await
}

pub async fn list(pool: &SqlitePool) -> sqlx::Result<Vec<DatasetRow>> {
    sqlx::query_as(
        "SELECT id, name, kind, points, joints, created_at FROM datasets ORDER BY id DESC",
    )
    .fetch_all(pool)
    .await
}

pub async fn get(pool: &SqlitePool, id: i64) -> sqlx::Result<Option<DatasetRow>> {
    sqlx::query_as("SELECT id, name, kind, points, joints, created_at FROM datasets WHERE id = ?")
        .bind(id)
        .fetch_optional(pool)
        .await
}

pub async fn csv(pool: &SqlitePool, id: i64) -> sqlx::Result<Option<Vec<u8>>> {
    sqlx::query_scalar("SELECT csv FROM datasets WHERE id = ?")
        .bind(id)
        .fetch_optional(pool)
        .await
}

pub enum Deleted {
    Yes,
    NotFound,
    InUse,
}

/// Deletes a dataset unless a queued or running job uses it; one statement, so no job can slip
/// in between the check and the delete.
pub async fn delete(pool: &SqlitePool, id: i64) -> sqlx::Result<Deleted> {
    let done = sqlx::query(
        "DELETE FROM datasets WHERE id = ?1 AND NOT EXISTS (
             SELECT 1 FROM jobs WHERE (dataset_id = ?1 OR validation_dataset_id = ?1)
             AND status IN ('queued', 'running'))",
    )
    .bind(id)
    .execute(pool)
    .await?;
    if done.rows_affected() > 0 {
        return Ok(Deleted::Yes);
    }
    Ok(match get(pool, id).await? {
        Some(_) => Deleted::InUse,
        None => Deleted::NotFound,
    })
}
