//! Rendered `GET /api/jobs/{id}` bodies, kept so that polling a job costs no database round trip.
//!
//! An entry is served only while no write of this process that could touch its job has finished
//! since it was read (`db::jobs::version`: the job's own writes, and writes of no known job) and
//! for at most `FRESH` (the bound on how stale a view can be when another process shares the
//! database file). Reading the version before the query makes this safe: a write that commits
//! after the read bumps the version after that, so the entry is dead. Other jobs' writes leave
//! it alone, so a busy queue does not empty the cache.

use crate::db::jobs::Version;
use axum::body::Bytes;
use std::collections::HashMap;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// How long a view may be served at most, whatever this process wrote.
pub const FRESH: Duration = Duration::from_millis(50);
/// Views kept at most; when full, the cache starts afresh (dead entries go first anyway).
const CAPACITY: usize = 256;
/// Bytes of views kept at most; a body larger than a sixteenth of it is not kept at all.
const BYTES: usize = 32 * 1024 * 1024;

struct View {
    /// The job's row id, which its version is kept under.
    id: i64,
    version: Version,
    read_at: Instant,
    body: Bytes,
}

#[derive(Default)]
pub struct JobViews {
    views: Mutex<Views>,
}

#[derive(Default)]
struct Views {
    map: HashMap<String, View>,
    bytes: usize,
}

impl JobViews {
    /// The body of job `uid`, if it was read at `version` (its version now) and within `FRESH`.
    pub fn get(&self, uid: &str, version: Version, now: Instant) -> Option<Bytes> {
        let views = self.lock();
        let v = views.map.get(uid)?;
        (v.version == version && now.duration_since(v.read_at) < FRESH).then(|| v.body.clone())
    }

    /// The row id of job `uid`, if a view of it is kept (alive or not).
    pub fn id_of(&self, uid: &str) -> Option<i64> {
        self.lock().map.get(uid).map(|v| v.id)
    }

    /// Keeps `body` of job `uid` (row `id`), read from the database at `read_at` after its
    /// version was `version`.
    pub fn put(&self, uid: String, id: i64, version: Version, read_at: Instant, body: Bytes) {
        if body.len() > BYTES / 16 {
            return;
        }
        let mut guard = self.lock();
        let views = &mut *guard;
        if let Some(old) = views.map.remove(&uid) {
            views.bytes -= old.body.len();
        }
        if views.map.len() >= CAPACITY || views.bytes + body.len() > BYTES {
            views
                .map
                .retain(|_, v| read_at.duration_since(v.read_at) < FRESH);
            views.bytes = views.map.values().map(|v| v.body.len()).sum();
            if views.map.len() >= CAPACITY || views.bytes + body.len() > BYTES {
                views.map.clear();
                views.bytes = 0;
            }
        }
        views.bytes += body.len();
        views.map.insert(
            uid,
            View {
                id,
                version,
                read_at,
                body,
            },
        );
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Views> {
        self.views.lock().unwrap_or_else(|e| e.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(n: u64) -> Version {
        Version::at(0, n)
    }

    #[test]
    fn a_view_is_served_until_a_write_to_its_job_or_its_age_ends_it() {
        let cache = JobViews::default();
        let t0 = Instant::now();
        cache.put("7".into(), 7, v(3), t0, Bytes::from_static(b"{\"id\":7}"));
        assert_eq!(
            cache.get("7", v(3), t0).as_deref(),
            Some(&b"{\"id\":7}"[..])
        );
        assert!(cache.get("8", v(3), t0).is_none(), "another job");
        assert!(cache.get("7", v(4), t0).is_none(), "a write to it since");
        assert!(cache.get("7", v(3), t0 + FRESH).is_none(), "too old");
        assert_eq!(cache.id_of("7"), Some(7), "its row id is kept");
        assert_eq!(cache.id_of("8"), None);
    }

    #[test]
    fn a_full_cache_drops_old_views_first() {
        let cache = JobViews::default();
        let t0 = Instant::now();
        for id in 0..CAPACITY as i64 {
            cache.put(id.to_string(), id, v(1), t0, Bytes::from_static(b"old"));
        }
        cache.put(
            "-1".into(),
            -1,
            v(2),
            t0 + FRESH,
            Bytes::from_static(b"new"),
        );
        assert!(cache.get("-1", v(2), t0 + FRESH).is_some());
        assert_eq!(cache.lock().map.len(), 1);
    }

    #[test]
    fn the_cache_holds_a_bounded_number_of_bytes() {
        let cache = JobViews::default();
        let t0 = Instant::now();
        let big = Bytes::from(vec![b' '; BYTES / 16]);
        for id in 0..CAPACITY as i64 {
            cache.put(id.to_string(), id, v(1), t0, big.clone());
            assert!(cache.lock().bytes <= BYTES);
        }
        let views = cache.lock();
        assert!(views.map.len() <= 16, "{} views", views.map.len());
        assert_eq!(
            views.bytes,
            views.map.values().map(|v| v.body.len()).sum::<usize>()
        );
        drop(views);
        cache.put(
            "-1".into(),
            -1,
            v(1),
            t0,
            Bytes::from(vec![b' '; BYTES / 16 + 1]),
        );
        assert!(cache.get("-1", v(1), t0).is_none(), "too large to keep");
    }
}
