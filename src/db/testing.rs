//! What the tests do to a database and no product code may: store an entry unescaped or
//! backdated, read every token hash, rewrite a job's past, try to change the append-only audit
//! log, provoke the storage faults, make a PostgreSQL database. Public, and hidden from the docs, only
//! because the integration tests are crates of their own; nothing in `src/` calls it.

use super::audit::{self, Entry};
use super::{Db, with_pool};

/// Stores an audit entry as it is given, not bounded and escaped as [`audit::append`] does:
/// an entry as a release before the escaping stored it.
pub async fn append_unescaped(db: &Db, e: &Entry) -> sqlx::Result<()> {
    audit::insert(db, e).await
}

/// The token hash of every account, as stored (the product only looks one up).
pub async fn token_hashes(db: &Db) -> sqlx::Result<Vec<Vec<u8>>> {
    with_pool!(db, p => sqlx::query_scalar("SELECT token_hash FROM users")
        .fetch_all(p)
        .await)
}

/// Tries to change every audit entry's actor; the triggers of migration 0005 refuse it.
pub async fn rewrite_audit(db: &Db) -> sqlx::Result<()> {
    with_pool!(db, p => sqlx::query("UPDATE audit SET actor = 'x'")
        .execute(p)
        .await
        .map(|_| ()))
}

/// Tries to delete the audit log; the triggers of migration 0005 refuse it.
pub async fn erase_audit(db: &Db) -> sqlx::Result<()> {
    with_pool!(db, p => sqlx::query("DELETE FROM audit")
        .execute(p)
        .await
        .map(|_| ()))
}

/// Moves a job's times back to `at` (stored text, e.g. `2000-01-01T00:00:00.000Z`): when it
/// was created, and when it finished if it did.
pub async fn backdate_job(db: &Db, id: i64, at: &str) -> sqlx::Result<()> {
    with_pool!(db, p => sqlx::query(
        "UPDATE jobs SET created_at = $2,
             finished_at = CASE WHEN finished_at IS NULL THEN NULL ELSE $2 END
         WHERE id = $1",
    )
    .bind(id)
    .bind(at)
    .execute(p)
    .await
    .map(|_| ()))
}

/// The refusal of a statement about a table that does not exist: a bug, not a fault that
/// passes.
pub async fn unknown_table_error(db: &Db) -> sqlx::Error {
    let done = with_pool!(db, p => sqlx::query("SELECT * FROM no_such_table")
        .execute(p)
        .await
        .map(|_| ()));
    done.expect_err("no table of that name exists")
}

/// SQLite: a real SQLITE_FULL, a write past the page limit of a connection held to the file's
/// current size. `None` on PostgreSQL, where a full disk cannot be made here.
pub async fn full_error(db: &Db) -> Option<sqlx::Error> {
    let Db::Sqlite(pool) = db else { return None };
    let mut conn = pool.acquire().await.expect("a connection");
    let pages: i64 = sqlx::query_scalar("PRAGMA page_count")
        .fetch_one(&mut *conn)
        .await
        .expect("the page count");
    sqlx::query(sqlx::AssertSqlSafe(format!(
        "PRAGMA max_page_count = {pages}"
    )))
    .execute(&mut *conn)
    .await
    .expect("a page limit");
    let full = sqlx::query("INSERT INTO robots (name, spec) VALUES ('big', ?)")
        .bind("x".repeat(200_000))
        .execute(&mut *conn)
        .await
        .expect_err("a write past the page limit is refused");
    // Not back into the pool with its limit.
    drop(conn.detach());
    Some(full)
}

/// A real refusal of a write by a read-only database: SQLite's SQLITE_READONLY through a
/// read-only connection to the file; PostgreSQL's 25006 in a read-only transaction (as on a
/// standby, or a server put in read-only mode).
pub async fn read_only_error(db: &Db) -> sqlx::Error {
    let insert = "INSERT INTO robots (name, spec) VALUES ('r', '{}')";
    let refused = match db {
        Db::Sqlite(pool) => {
            let opts = sqlx::sqlite::SqliteConnectOptions::new()
                .filename(pool.connect_options().get_filename())
                .read_only(true);
            let ro = sqlx::SqlitePool::connect_with(opts)
                .await
                .expect("a read-only connection");
            sqlx::query(insert).execute(&ro).await.map(|_| ())
        }
        Db::Postgres(pool) => {
            let mut conn = pool.acquire().await.expect("a connection");
            sqlx::query("SET default_transaction_read_only = on")
                .execute(&mut *conn)
                .await
                .expect("read-only transactions");
            let refused = sqlx::query(insert).execute(&mut *conn).await.map(|_| ());
            // Not back into the pool read-only.
            drop(conn.detach());
            refused
        }
    };
    refused.expect_err("a read-only database takes no write")
}

/// Creates a new, empty database on the PostgreSQL server `server` (a URL without a database
/// name, whose user may CREATE DATABASE); its URL.
pub async fn create_postgres_database(server: &str) -> sqlx::Result<String> {
    let server = server.trim_end_matches('/');
    let name = format!("kt_{}", uuid::Uuid::now_v7().simple());
    let admin = sqlx::PgPool::connect(&format!("{server}/postgres")).await?;
    let made = sqlx::query(sqlx::AssertSqlSafe(format!("CREATE DATABASE {name}")))
        .execute(&admin)
        .await;
    admin.close().await;
    made.map(|_| format!("{server}/{name}"))
}

/// Stores an audit entry written at `at` (stored text, e.g. `2000-01-01T00:00:00.000Z`), as if
/// it were that old: entries cannot be backdated once stored.
pub async fn append_at(db: &Db, e: &Entry, at: &str) -> sqlx::Result<()> {
    with_pool!(db, p => sqlx::query(
        "INSERT INTO audit (at, actor, action, method, path, status, outcome)
         VALUES ($1, $2, $3, $4, $5, $6, $7)",
    )
    .bind(at)
    .bind(&e.actor)
    .bind(&e.action)
    .bind(&e.method)
    .bind(&e.path)
    .bind(e.status)
    .bind(&e.outcome)
    .execute(p)
    .await
    .map(|_| ()))
}

/// Rows in the archive's guard (migration 0007): none outside an archive's transaction.
pub async fn archive_guard_rows(db: &Db) -> sqlx::Result<i64> {
    with_pool!(db, p => sqlx::query_scalar("SELECT COUNT(*) FROM audit_archive_guard")
        .fetch_one(p)
        .await)
}
