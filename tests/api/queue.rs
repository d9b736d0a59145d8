//! The queue's SQL on its own: claims, fencing on (id, attempt), lease recovery.

use kincal::db::{self, jobs::Outcome};

async fn pool_with_job() -> (tempfile::TempDir, sqlx::SqlitePool, i64) {
    let dir = tempfile::tempdir().unwrap();
    let pool = db::connect(&dir.path().join("q.db")).await.unwrap();
    let ds = db::datasets::insert(
        &pool,
        db::datasets::NewDataset {
            name: "d",
            kind: "3d",
            points: 3,
            joints: 6,
            csv: b"x",
        },
    )
    .await
    .unwrap();
    let new = db::jobs::NewJob {
        dataset_id: ds.id,
        validation_dataset_id: None,
        request: "{}",
        robot: "{}",
        seed: 1,
    };
    let db::jobs::Submitted::Queued(id) = db::jobs::insert(&pool, new, 10).await.unwrap() else {
        panic!("not queued");
    };
    (dir, pool, id)
}

/// Claims the oldest queued job for `owner`, its lease ending `lease_ms` from now.
async fn claim(pool: &sqlx::SqlitePool, owner: &str, lease_ms: i64) -> Option<db::jobs::Claimed> {
    db::jobs::claim(pool, owner, db::now_ms() + lease_ms)
        .await
        .unwrap()
}

async fn status(pool: &sqlx::SqlitePool, id: i64) -> (String, i64) {
    let j = db::jobs::get(pool, id).await.unwrap().unwrap();
    (j.status, j.attempt)
}

#[tokio::test]
async fn a_claim_takes_the_job_once() {
    let (_d, pool, id) = pool_with_job().await;
    let c = claim(&pool, "a", 10_000).await.unwrap();
    assert_eq!((c.id, c.attempt), (id, 1));
    assert!(claim(&pool, "b", 10_000).await.is_none());
}

#[tokio::test]
async fn a_stale_attempt_can_write_nothing_after_its_lease_was_recovered() {
    let (_d, pool, id) = pool_with_job().await;
    claim(&pool, "a", -1).await.unwrap();
    assert_eq!(
        db::jobs::recover(&pool, Some(db::now_ms()), 3)
            .await
            .unwrap(),
        1
    );
    assert_eq!(status(&pool, id).await, ("queued".into(), 1));
    let second = claim(&pool, "b", 10_000).await.unwrap();
    assert_eq!(second.attempt, 2);
    // The first worker wakes up: every write of attempt 1 is refused.
    assert!(
        db::jobs::heartbeat(&pool, id, 1, db::now_ms() + 10_000, 0.5)
            .await
            .unwrap()
            .is_none()
    );
    assert!(!db::jobs::set_progress(&pool, id, 1, 0.9).await.unwrap());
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
async fn a_live_lease_is_not_recovered_but_restart_recovery_takes_it() {
    let (_d, pool, id) = pool_with_job().await;
    claim(&pool, "a", 60_000).await.unwrap();
    assert_eq!(
        db::jobs::recover(&pool, Some(db::now_ms()), 3)
            .await
            .unwrap(),
        0
    );
    assert_eq!(db::jobs::recover(&pool, None, 3).await.unwrap(), 1);
    assert_eq!(status(&pool, id).await, ("queued".into(), 1));
}

#[tokio::test]
async fn a_job_whose_worker_keeps_dying_fails_after_max_attempts() {
    let (_d, pool, id) = pool_with_job().await;
    for attempt in 1..=3 {
        let c = claim(&pool, "a", -1).await.unwrap();
        assert_eq!(c.attempt, attempt);
        db::jobs::recover(&pool, Some(db::now_ms()), 3)
            .await
            .unwrap();
    }
    let j = db::jobs::get(&pool, id).await.unwrap().unwrap();
    assert_eq!(j.status, "failed");
    assert!(j.error.unwrap().contains("3 times"));
    assert!(claim(&pool, "a", 0).await.is_none());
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
    assert_eq!(status(&pool, id).await, ("queued".into(), 1));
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
    assert_eq!(status(&pool, id).await, ("cancelled".into(), 2));
}
