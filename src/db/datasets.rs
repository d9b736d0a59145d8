use super::dialect::begin_checked_write;
use super::{Db, first, with_pool};
use crate::dataset::{OptionError, ParseOptions, Source};

#[derive(Debug, Clone, sqlx::FromRow)]
pub struct DatasetRow {
    /// The internal row id.
    pub id: i64,
    /// The public id (a UUIDv7, see migration 0006).
    pub uid: String,
    pub name: String,
    pub kind: String,
    pub points: i64,
    pub joints: i64,
    pub created_at: String,
    pub length_unit: String,
    pub angle_unit: String,
    pub delimiter: Option<String>,
    pub columns: Option<String>,
    /// True when the dataset is a joints file paired with a positions file.
    pub paired: bool,
    /// The targets' labels as a JSON array (NULL: one target).
    pub targets: Option<String>,
    /// Who uploaded it (NULL: accounts were off).
    pub owner: Option<String>,
}

/// The columns of a `DatasetRow`, as a literal so queries stay `&'static str`.
macro_rules! row_columns {
    () => {
        "id, uid, name, kind, points, joints, created_at, length_unit, angle_unit, delimiter, \
         columns, positions_csv IS NOT NULL AS paired, targets, owner"
    };
}

pub struct NewDataset<'a> {
    pub name: &'a str,
    pub kind: &'a str,
    pub points: i64,
    pub joints: i64,
    pub csv: &'a [u8],
    /// Who uploads it (None: accounts are off).
    pub owner: Option<&'a str>,
}

/// Stores a dataset in kincal's own format (a header, commas, mm and degrees).
pub async fn insert(db: &Db, d: NewDataset<'_>) -> sqlx::Result<DatasetRow> {
    insert_with(db, d, &[], &ParseOptions::default(), &[], i64::MAX)
        .await?
        .ok_or(sqlx::Error::RowNotFound)
}

/// Stores a dataset with the positions files of a pair (one per target; none for one file),
/// how to read the files and its targets' labels, in one transaction, unless `max_datasets`
/// are stored already (`None` then, nothing stored): the count and the insert are one
/// statement, so two uploads cannot both take the last slot.
pub async fn insert_with(
    db: &Db,
    d: NewDataset<'_>,
    positions: &[Vec<u8>],
    opts: &ParseOptions,
    targets: &[String],
    max_datasets: i64,
) -> sqlx::Result<Option<DatasetRow>> {
    let sql = concat!(
        "INSERT INTO datasets (uid, name, kind, points, joints, csv, positions_csv, length_unit,
             angle_unit, delimiter, columns, targets, owner)
         SELECT $1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13
         WHERE (SELECT COUNT(*) FROM datasets) < $14
         RETURNING ",
        row_columns!()
    );
    let uid = super::new_uid();
    let targets = (targets.len() > 1).then(|| serde_json::to_string(targets).unwrap_or_default());
    with_pool!(db, p => {
        let mut tx = begin_checked_write(db.dialect(), p).await?;
        let row: Option<DatasetRow> = sqlx::query_as(sql)
            .bind(&uid)
            .bind(d.name)
            .bind(d.kind)
            .bind(d.points)
            .bind(d.joints)
            .bind(d.csv)
            .bind(positions.first())
            .bind(opts.length_unit.as_str())
            .bind(opts.angle_unit.as_str())
            .bind(opts.delimiter.map(|d| d.as_str()))
            .bind(opts.columns.as_ref().map(|c| c.join(",")))
            .bind(&targets)
            .bind(d.owner)
            .bind(max_datasets)
            // `fetch_all`: see `db::first` (a commit error must not be lost).
            .fetch_all(&mut *tx)
            .await
            .map(first)?;
        let Some(row) = row else {
            tx.rollback().await?;
            return Ok(None);
        };
        for (k, csv) in positions.iter().enumerate().skip(1) {
            sqlx::query("INSERT INTO dataset_positions (dataset_id, target, csv) VALUES ($1, $2, $3)")
                .bind(row.id)
                .bind(k as i64 + 1)
                .bind(csv)
                .execute(&mut *tx)
                .await?;
        }
        tx.commit().await?;
        Ok(Some(row))
    })
}

pub async fn list(db: &Db) -> sqlx::Result<Vec<DatasetRow>> {
    with_pool!(db, p => sqlx::query_as(concat!(
        "SELECT ",
        row_columns!(),
        " FROM datasets ORDER BY uid DESC"
    ))
    .fetch_all(p)
    .await)
}

/// The row id of the dataset with public id `uid`.
pub async fn id_of(db: &Db, uid: &str) -> sqlx::Result<Option<i64>> {
    with_pool!(db, p => sqlx::query_scalar("SELECT id FROM datasets WHERE uid = $1")
        .bind(uid)
        .fetch_optional(p)
        .await)
}

pub async fn get(db: &Db, id: i64) -> sqlx::Result<Option<DatasetRow>> {
    with_pool!(db, p => sqlx::query_as(concat!(
        "SELECT ",
        row_columns!(),
        " FROM datasets WHERE id = $1"
    ))
    .bind(id)
    .fetch_optional(p)
    .await)
}

/// The bytes that were sent (the joints file of a pair).
pub async fn csv(db: &Db, id: i64) -> sqlx::Result<Option<Vec<u8>>> {
    with_pool!(db, p => sqlx::query_scalar("SELECT csv FROM datasets WHERE id = $1")
        .bind(id)
        .fetch_optional(p)
        .await)
}

#[derive(sqlx::FromRow)]
struct SourceRow {
    csv: Vec<u8>,
    positions_csv: Option<Vec<u8>>,
    length_unit: String,
    angle_unit: String,
    delimiter: Option<String>,
    columns: Option<String>,
}

fn decode(e: OptionError) -> sqlx::Error {
    sqlx::Error::Decode(e.into())
}

/// The file(s) of a dataset and how to read them.
pub async fn source(db: &Db, id: i64) -> sqlx::Result<Option<Source>> {
    let row: Option<SourceRow> = with_pool!(db, p => sqlx::query_as(
        "SELECT csv, positions_csv, length_unit, angle_unit, delimiter, columns
         FROM datasets WHERE id = $1",
    )
    .bind(id)
    .fetch_optional(p)
    .await)?;
    let Some(r) = row else { return Ok(None) };
    let options = ParseOptions {
        length_unit: r.length_unit.parse().map_err(decode)?,
        angle_unit: r.angle_unit.parse().map_err(decode)?,
        delimiter: r.delimiter.map(|d| d.parse()).transpose().map_err(decode)?,
        columns: r
            .columns
            .map(|c| crate::dataset::parse_columns(&c))
            .transpose()
            .map_err(decode)?,
        euler: Default::default(),
    };
    let mut positions: Vec<Vec<u8>> = r.positions_csv.into_iter().collect();
    if !positions.is_empty() {
        let more: Vec<Vec<u8>> = with_pool!(db, p => sqlx::query_scalar(
            "SELECT csv FROM dataset_positions WHERE dataset_id = $1 ORDER BY target",
        )
        .bind(id)
        .fetch_all(p)
        .await)?;
        positions.extend(more);
    }
    Ok(Some(Source {
        data: r.csv,
        positions,
        options,
    }))
}

pub enum Deleted {
    Yes,
    NotFound,
    InUse,
}

/// Deletes a dataset unless a queued or running job uses it; one statement, so no job can slip
/// in between the check and the delete.
pub async fn delete(db: &Db, id: i64) -> sqlx::Result<Deleted> {
    // On PostgreSQL the quota lock serialises this with job inserts, so no job can be queued
    // for the dataset between the check and the delete (READ COMMITTED would let one in).
    let done: u64 = with_pool!(db, p => {
        let mut tx = begin_checked_write(db.dialect(), p).await?;
        let done = sqlx::query(
            "DELETE FROM datasets WHERE id = $1 AND NOT EXISTS (
                 SELECT 1 FROM jobs WHERE (dataset_id = $1 OR validation_dataset_id = $1)
                 AND status IN ('queued', 'running'))",
        )
        .bind(id)
        .execute(&mut *tx)
        .await?;
        tx.commit().await?;
        done.rows_affected()
    });
    if done > 0 {
        return Ok(Deleted::Yes);
    }
    Ok(match get(db, id).await? {
        Some(_) => Deleted::InUse,
        None => Deleted::NotFound,
    })
}

/// One page of datasets, newest first: at most `limit` with a public id below `before` (ids
/// sort by age), only `owner`'s when given.
pub async fn list_page(
    db: &Db,
    owner: Option<&str>,
    before: Option<&str>,
    limit: i64,
) -> sqlx::Result<Vec<DatasetRow>> {
    with_pool!(db, p => sqlx::query_as(concat!(
        "SELECT ",
        row_columns!(),
        " FROM datasets WHERE ($1 IS NULL OR uid < $1) AND ($3 IS NULL OR lower(owner) = lower($3))
         ORDER BY uid DESC LIMIT $2"
    ))
    .bind(before)
    .bind(limit)
    .bind(owner)
    .fetch_all(p)
    .await)
}
