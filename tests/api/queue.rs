//! The queue's SQL on its own: claims, fencing on (id, claims), lease recovery and crash
//! charging, graceful hand-backs, retention, quotas and the mapping of storage faults.

use crate::helpers::fresh_db;
use kincal::db::{self, Db, jobs::Outcome};
use std::time::Duration;

async fn pool_with_jobs(n: usize) -> (tempfile::TempDir, Db, Vec<i64>) {
    let dir = tempfile::tempdir().unwrap();
    let pool = db::connect(&fresh_db(dir.path()).await).await.unwrap();
    let ds = db::datasets::insert(
        &pool,
        db::datasets::NewDataset {
            name: "d",
            kind: "3d",
            points: 3,
            joints: 6,
            csv: b"x",
            owner: None,
        },
    )
    .await
    .unwrap();
    let mut ids = Vec::new();
    for seed in 0..n {
        let new = db::jobs::NewJob {
            kind: db::jobs::JobKind::Calibrate,
            dataset_id: Some(ds.id),
            validation_dataset_id: None,
            request: "{}",
            robot: "{}",
            seed: seed as i64,
            owner: None,
        };
        let db::jobs::Submitted::Queued(id, _) = db::jobs::insert(
            &pool,
            new,
            db::jobs::QueueQuota {
                total: 10,
                per_user: 10,
            },
        )
        .await
        .unwrap() else {
            panic!("not queued");
        };
        ids.push(id);
    }
    (dir, pool, ids)
}

async fn pool_with_job() -> (tempfile::TempDir, Db, i64) {
    let (d, p, ids) = pool_with_jobs(1).await;
    (d, p, ids[0])
}

/// Claims the oldest queued job for `owner` (running nothing else), its lease ending
/// `lease_ms` from now.
async fn claim(pool: &Db, owner: &str, lease_ms: i64) -> Option<db::jobs::Claimed> {
    db::jobs::claim(pool, owner, db::now_ms() + lease_ms, true)
        .await
        .unwrap()
}

async fn recover(pool: &Db) -> db::jobs::Recovered {
    db::jobs::recover(pool, db::now_ms(), 3, &[]).await.unwrap()
}

async fn status(pool: &Db, id: i64) -> (String, i64) {
    let j = db::jobs::get(pool, id).await.unwrap().unwrap();
    (j.status.to_string(), j.attempt)
}

/// (crashes, solo) of a job.
async fn charged(pool: &Db, id: i64) -> (i64, bool) {
    let t = db::jobs::tries(pool, id).await.unwrap().unwrap();
    (t.crashes, t.solo)
}

#[tokio::test]
async fn a_claim_takes_the_job_once() {
    let (_d, pool, id) = pool_with_job().await;
    let c = claim(&pool, "a", 10_000).await.unwrap();
    assert_eq!((c.id, c.attempt, c.claim), (id, 1, 1));
    assert!(claim(&pool, "b", 10_000).await.is_none());
}

#[tokio::test]
async fn a_stale_claim_can_write_nothing_after_its_lease_was_recovered() {
    let (_d, pool, id) = pool_with_job().await;
    claim(&pool, "a", -1).await.unwrap();
    let r = recover(&pool).await;
    assert_eq!((r.requeued, r.failed), (1, 0));
    assert_eq!(status(&pool, id).await, ("queued".into(), 1));
    let second = claim(&pool, "b", 10_000).await.unwrap();
    assert_eq!((second.attempt, second.claim), (2, 2));
    // The first worker wakes up: every write of claim 1 is refused.
    assert!(
        db::jobs::heartbeat(&pool, id, 1, db::now_ms() + 10_000, 0.5)
            .await
            .unwrap()
            .is_none()
    );
    assert!(!db::jobs::set_progress(&pool, id, 1, 0.9).await.unwrap());
    assert!(
        !db::jobs::extend_lease(&pool, id, 1, db::now_ms() + 10_000)
            .await
            .unwrap()
    );
    assert!(
        !db::jobs::finish(&pool, id, 1, Outcome::Succeeded("{\"old\":1}"))
            .await
            .unwrap()
    );
    assert!(
        db::jobs::finish(&pool, id, 2, Outcome::Succeeded("{\"new\":2}"))
            .await
            .unwrap()
    );
    let j = db::jobs::get(&pool, id).await.unwrap().unwrap();
    assert_eq!(
        (j.status.as_str(), j.attempt, j.result.as_deref()),
        ("succeeded", 2, Some("{\"new\":2}"))
    );
    assert!(
        !db::jobs::finish(&pool, id, 2, Outcome::Failed("late"))
            .await
            .unwrap()
    );
}

#[tokio::test]
async fn a_live_lease_is_never_recovered_only_an_expired_one() {
    let (_d, pool, id) = pool_with_job().await;
    claim(&pool, "a", 60_000).await.unwrap();
    // What a second process starting on the same database does: it must leave the job alone.
    assert_eq!(recover(&pool).await, db::jobs::Recovered::default());
    assert_eq!(status(&pool, id).await, ("running".into(), 1));
    // Once that lease has ended (a minute later), it is recovered.
    let later = db::now_ms() + 61_000;
    let r = db::jobs::recover(&pool, later, 3, &[]).await.unwrap();
    assert_eq!(r.requeued, 1);
    assert_eq!(status(&pool, id).await, ("queued".into(), 1));
}

#[tokio::test]
async fn a_held_job_is_not_recovered_by_its_own_process() {
    let (_d, pool, id) = pool_with_job().await;
    claim(&pool, "a", -1).await.unwrap();
    let r = db::jobs::recover(&pool, db::now_ms(), 3, &[id])
        .await
        .unwrap();
    assert_eq!(r, db::jobs::Recovered::default());
    assert_eq!(status(&pool, id).await, ("running".into(), 1));
}

#[tokio::test]
async fn a_job_whose_process_keeps_dying_fails_after_max_attempts() {
    let (_d, pool, id) = pool_with_job().await;
    for attempt in 1..=3 {
        let c = claim(&pool, "a", -1).await.unwrap();
        assert_eq!(c.attempt, attempt);
        recover(&pool).await;
        assert_eq!(charged(&pool, id).await.0, attempt);
    }
    let j = db::jobs::get(&pool, id).await.unwrap().unwrap();
    assert_eq!(j.status.as_str(), "failed");
    let err = j.error.unwrap();
    assert!(err.contains("3 times while it ran alone"), "{err}");
    assert!(claim(&pool, "a", 0).await.is_none());
}

#[tokio::test]
async fn graceful_hand_backs_do_not_count_only_the_crash_does() {
    let (_d, pool, id) = pool_with_job().await;
    // Two graceful restarts: the job is handed back each time, its attempt given back.
    for claim_no in 1..=2 {
        let c = claim(&pool, "a", 10_000).await.unwrap();
        assert_eq!((c.attempt, c.claim), (1, claim_no));
        assert!(
            db::jobs::finish(&pool, id, c.claim, Outcome::Stopped)
                .await
                .unwrap()
        );
        assert_eq!(status(&pool, id).await, ("queued".into(), 0));
    }
    // Then a crash: one expired lease, charged.
    let c = claim(&pool, "a", -1).await.unwrap();
    assert_eq!(c.attempt, 1);
    assert_eq!(recover(&pool).await.requeued, 1);
    assert_eq!(charged(&pool, id).await, (1, false));
    // With --max-attempts 3 the job is not failed ("stopped 3 times" before); it finishes.
    let c = claim(&pool, "b", 10_000).await.unwrap();
    assert_eq!((c.attempt, c.claim), (2, 4));
    assert!(
        db::jobs::finish(&pool, id, c.claim, Outcome::Succeeded("{}"))
            .await
            .unwrap()
    );
    assert_eq!(status(&pool, id).await, ("succeeded".into(), 2));
}

#[tokio::test]
async fn a_crash_beside_other_jobs_charges_none_and_isolates_the_culprit() {
    let (_d, pool, ids) = pool_with_jobs(2).await;
    let (culprit, neighbour) = (ids[0], ids[1]);
    // One process runs both and dies: neither is charged, both will run alone.
    let a = db::jobs::claim(&pool, "p1", db::now_ms() - 1, true)
        .await
        .unwrap()
        .unwrap();
    let b = db::jobs::claim(&pool, "p1", db::now_ms() - 1, false)
        .await
        .unwrap()
        .unwrap();
    assert_eq!((a.id, b.id), (culprit, neighbour));
    assert_eq!(recover(&pool).await.requeued, 2);
    assert_eq!(charged(&pool, culprit).await, (0, true));
    assert_eq!(charged(&pool, neighbour).await, (0, true));
    // A solo job is not claimed beside another run...
    assert!(
        db::jobs::claim(&pool, "p2", db::now_ms() + 10_000, false)
            .await
            .unwrap()
            .is_none()
    );
    // ...only by an idle process. Alone, the culprit dies again and again: charged each time.
    for crashes in 1..=3 {
        let c = claim(&pool, "p2", -1).await.unwrap();
        assert_eq!((c.id, c.solo), (culprit, true));
        recover(&pool).await;
        assert_eq!(charged(&pool, culprit).await.0, crashes);
    }
    assert_eq!(status(&pool, culprit).await.0, "failed");
    // The neighbour was never charged and runs to the end.
    let c = claim(&pool, "p3", 10_000).await.unwrap();
    assert_eq!(c.id, neighbour);
    assert!(
        db::jobs::finish(&pool, neighbour, c.claim, Outcome::Succeeded("{}"))
            .await
            .unwrap()
    );
    assert_eq!(status(&pool, neighbour).await, ("succeeded".into(), 2));
    assert_eq!(charged(&pool, neighbour).await.0, 0);
}

#[tokio::test]
async fn a_stopped_run_is_requeued_unless_a_user_cancelled_it() {
    let (_d, pool, id) = pool_with_job().await;
    claim(&pool, "a", 10_000).await.unwrap();
    assert!(
        db::jobs::finish(&pool, id, 1, Outcome::Stopped)
            .await
            .unwrap()
    );
    assert_eq!(status(&pool, id).await, ("queued".into(), 0));
    claim(&pool, "a", 10_000).await.unwrap();
    assert!(matches!(
        db::jobs::request_cancel(&pool, id).await.unwrap(),
        db::jobs::Cancel::Requested
    ));
    assert!(
        db::jobs::finish(&pool, id, 2, Outcome::Stopped)
            .await
            .unwrap()
    );
    assert_eq!(status(&pool, id).await, ("cancelled".into(), 1));
}

#[tokio::test]
async fn retention_deletes_only_finished_jobs_past_their_age_with_their_results() {
    let (_d, pool, ids) = pool_with_jobs(3).await;
    for _ in 0..2 {
        let c = claim(&pool, "a", 10_000).await.unwrap();
        db::jobs::finish(&pool, c.id, c.claim, Outcome::Succeeded("{\"r\":1}"))
            .await
            .unwrap();
    }
    // The first finished two days ago; the second just now; the third is still queued.
    let long_ago = "2000-01-01T00:00:00.000Z";
    db::testing::backdate_job(&pool, ids[0], long_ago)
        .await
        .unwrap();
    let day = Duration::from_secs(86_400);
    assert_eq!(
        db::storage::delete_finished_before(&pool, day)
            .await
            .unwrap(),
        1
    );
    assert!(db::jobs::get(&pool, ids[0]).await.unwrap().is_none());
    let kept = db::jobs::get(&pool, ids[1]).await.unwrap().unwrap();
    assert_eq!(kept.result.as_deref(), Some("{\"r\":1}"));
    assert_eq!(status(&pool, ids[2]).await.0, "queued");
    // A queued job, however old, is never swept.
    tokio::time::sleep(Duration::from_millis(20)).await;
    db::testing::backdate_job(&pool, ids[2], long_ago)
        .await
        .unwrap();
    assert_eq!(
        db::storage::delete_finished_before(&pool, Duration::from_millis(1))
            .await
            .unwrap(),
        1,
        "only the second finished job goes"
    );
    assert_eq!(status(&pool, ids[2]).await.0, "queued");
}

#[tokio::test]
async fn quotas_refuse_new_data_and_store_nothing() {
    let (_d, pool, _) = pool_with_jobs(0).await;
    let new = || db::datasets::NewDataset {
        name: "e",
        kind: "3d",
        points: 3,
        joints: 6,
        csv: b"y",
        owner: None,
    };
    let opts = kincal::dataset::ParseOptions::default();
    // One dataset is stored already: a limit of 2 takes one more, then refuses.
    let second = db::datasets::insert_with(&pool, new(), &[], &opts, &[], 2)
        .await
        .unwrap();
    assert!(second.is_some());
    let third = db::datasets::insert_with(&pool, new(), &[], &opts, &[], 2)
        .await
        .unwrap();
    assert!(third.is_none());
    assert_eq!(db::datasets::list(&pool).await.unwrap().len(), 2);

    let used = db::storage::used_bytes(&pool).await.unwrap();
    assert!(used > 0);
    assert!(
        db::storage::over_quota(&pool, 1, None)
            .await
            .unwrap()
            .is_none()
    );
    assert!(
        db::storage::over_quota(&pool, 1_000, Some(used + 1_000))
            .await
            .unwrap()
            .is_none()
    );
    let msg = db::storage::over_quota(&pool, 1_001, Some(used + 1_000))
        .await
        .unwrap()
        .expect("refused");
    assert!(msg.contains("--max-db-mb"), "{msg}");
}

/// The answer to a database error, which must be classified as `fault`.
fn answer(e: sqlx::Error, fault: db::Fault) -> axum::response::Response {
    use axum::response::IntoResponse;
    assert_eq!(db::fault(&e), fault, "{e}");
    kincal::http::error::ApiError::Db(e).into_response()
}

/// A refusal that passes by itself: 503 with Retry-After.
fn assert_retry_later(e: sqlx::Error) {
    let resp = answer(e, db::Fault::Unavailable);
    assert_eq!(resp.status(), 503);
    assert_eq!(resp.headers()["retry-after"], "5");
}

/// A real SQLITE_FULL (a page limit on the connection) and a real SQLITE_READONLY (a read-only
/// connection) map to 507 and 503 with Retry-After; other errors stay 500. PostgreSQL's side:
/// a write refused by a read-only transaction (a standby, a server put in read-only mode:
/// SQLSTATE 25006) is a 503 with Retry-After. (A full disk, 53100, cannot be made there;
/// `db::tests` checks its code maps to 507.)
#[tokio::test]
async fn storage_faults_map_to_507_and_503() {
    let (_d, pool, _) = pool_with_jobs(0).await;
    let other = db::testing::unknown_table_error(&pool).await;
    assert_eq!(answer(other, db::Fault::Other).status(), 500);
    match db::testing::full_error(&pool).await {
        Some(full) => assert_eq!(answer(full, db::Fault::Full).status(), 507),
        None => assert_eq!(pool.dialect(), db::dialect::Dialect::Postgres),
    }
    assert_retry_later(db::testing::read_only_error(&pool).await);
}
