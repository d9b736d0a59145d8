//! `kincal db copy`: moves a service from its SQLite file to PostgreSQL. Every row of every
//! table is copied with its ids, in one PostgreSQL transaction, into a database that holds no
//! rows yet; the identity counters are then set past the copied ids, so new rows never reuse
//! one. The columns come from PostgreSQL's catalogue, so a table gained by a later migration
//! is copied without a change here, and a column SQLite lacks is refused rather than dropped.

use super::Db;
use anyhow::{Context, bail};
use sqlx::{Row, SqlitePool};

/// The tables in an order their references allow, with their identity column if any.
const TABLES: [(&str, Option<&str>); 6] = [
    ("datasets", Some("id")),
    ("dataset_positions", None),
    ("robots", None),
    ("users", Some("id")),
    ("jobs", Some("id")),
    ("audit", Some("id")),
];

/// Rows copied per table, in `TABLES` order.
pub type Counts = Vec<(&'static str, u64)>;

/// Copies everything from `from` (SQLite) to `to` (PostgreSQL), which must be migrated and
/// empty. The source should not change meanwhile: stop the service first.
pub async fn sqlite_to_postgres(from: &Db, to: &Db) -> anyhow::Result<Counts> {
    let (Db::Sqlite(src), Db::Postgres(dst)) = (from, to) else {
        bail!("copy goes from a SQLite file to a PostgreSQL database");
    };
    let mut tx = dst.begin().await?;
    for (table, _) in TABLES {
        let rows: i64 =
            sqlx::query_scalar(sqlx::AssertSqlSafe(format!("SELECT COUNT(*) FROM {table}")))
                .fetch_one(&mut *tx)
                .await?;
        if rows > 0 {
            bail!(
                "the PostgreSQL database already holds {rows} rows in {table}: copy only into a new, empty database"
            );
        }
    }
    let mut counts = Counts::new();
    for (table, identity) in TABLES {
        let columns: Vec<(String, String)> = sqlx::query_as(
            "SELECT column_name::text, data_type::text FROM information_schema.columns
             WHERE table_schema = current_schema() AND table_name = $1 ORDER BY ordinal_position",
        )
        .bind(table)
        .fetch_all(&mut *tx)
        .await?;
        let n = copy_table(src, &mut tx, table, &columns)
            .await
            .with_context(|| format!("copying {table}"))?;
        // Past the copied ids, and past those SQLite's AUTOINCREMENT handed out to rows since
        // deleted: an id is never used twice.
        if let Some(id) = identity {
            let seq: Option<i64> =
                sqlx::query_scalar("SELECT seq FROM sqlite_sequence WHERE name = $1")
                    .bind(table)
                    .fetch_optional(src)
                    .await?;
            sqlx::query(sqlx::AssertSqlSafe(format!(
                "SELECT setval(pg_get_serial_sequence('{table}', '{id}'),
                               GREATEST((SELECT MAX({id}) FROM {table}), $1, 0) + 1, false)"
            )))
            .bind(seq.unwrap_or(0))
            .execute(&mut *tx)
            .await?;
        }
        counts.push((table, n));
    }
    tx.commit().await?;
    Ok(counts)
}

async fn copy_table(
    src: &SqlitePool,
    tx: &mut sqlx::PgConnection,
    table: &str,
    columns: &[(String, String)],
) -> anyhow::Result<u64> {
    let names: Vec<&str> = columns.iter().map(|(c, _)| c.as_str()).collect();
    let list = names.join(", ");
    let rows = sqlx::query(sqlx::AssertSqlSafe(format!("SELECT {list} FROM {table}")))
        .fetch_all(src)
        .await
        .with_context(|| format!("reading {table} from the SQLite file (columns {list})"))?;
    let params: Vec<String> = (1..=names.len()).map(|i| format!("${i}")).collect();
    let insert = format!(
        "INSERT INTO {table} ({list}) OVERRIDING SYSTEM VALUE VALUES ({})",
        params.join(", ")
    );
    let mut n = 0;
    for row in &rows {
        let mut q = sqlx::query(sqlx::AssertSqlSafe(insert.clone()));
        for (i, (name, ty)) in columns.iter().enumerate() {
            let at = || format!("{table}.{name}");
            q = match ty.as_str() {
                "bigint" => q.bind(row.try_get::<Option<i64>, _>(i).with_context(at)?),
                "boolean" => q.bind(row.try_get::<Option<bool>, _>(i).with_context(at)?),
                "double precision" => q.bind(row.try_get::<Option<f64>, _>(i).with_context(at)?),
                "bytea" => q.bind(row.try_get::<Option<Vec<u8>>, _>(i).with_context(at)?),
                "text" => q.bind(row.try_get::<Option<String>, _>(i).with_context(at)?),
                other => bail!("{}: no copy for the PostgreSQL type {other}", at()),
            };
        }
        q.execute(&mut *tx).await?;
        n += 1;
    }
    Ok(n)
}
