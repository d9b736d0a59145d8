//! Rendered `GET /api/jobs/{id}` bodies, kept so that polling a job costs no database round trip.
//!
//! An entry is served only while no job write has finished in this process since it was read
//! (`db::jobs::writes`) and for at most `FRESH` (the bound on how stale a view can be when another
//! process shares the database file). Reading the counter before the query makes this safe: a
//! write that commits after the read bumps the counter after that, so the entry is dead.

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
    writes: u64,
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
    /// The body of job `id`, if it was read after the `writes`-th job write and within `FRESH`.
    pub fn get(&self, id: &str, writes: u64, now: Instant) -> Option<Bytes> {
        let views = self.lock();
        let v = views.map.get(id)?;
        (v.writes == writes && now.duration_since(v.read_at) < FRESH).then(|| v.body.clone())
    }

    /// Keeps `body`, read from the database after the `writes`-th job write, at `read_at`.
    pub fn put(&self, id: String, writes: u64, read_at: Instant, body: Bytes) {
        if body.len() > BYTES / 16 {
            return;
        }
        let mut guard = self.lock();
        let views = &mut *guard;
        if let Some(old) = views.map.remove(&id) {
            views.bytes -= old.body.len();
        }
        if views.map.len() >= CAPACITY || views.bytes + body.len() > BYTES {
            views
                .map
                .retain(|_, v| v.writes == writes && read_at.duration_since(v.read_at) < FRESH);
            views.bytes = views.map.values().map(|v| v.body.len()).sum();
            if views.map.len() >= CAPACITY || views.bytes + body.len() > BYTES {
                views.map.clear();
                views.bytes = 0;
            }
        }
        views.bytes += body.len();
        views.map.insert(
            id,
            View {
                writes,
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

    #[test]
    fn a_view_is_served_until_a_job_write_or_its_age_ends_it() {
        let cache = JobViews::default();
        let t0 = Instant::now();
        cache.put("7".into(), 3, t0, Bytes::from_static(b"{\"id\":7}"));
        assert_eq!(cache.get("7", 3, t0).as_deref(), Some(&b"{\"id\":7}"[..]));
        assert!(cache.get("8", 3, t0).is_none(), "another job");
        assert!(cache.get("7", 4, t0).is_none(), "a job write since");
        assert!(cache.get("7", 3, t0 + FRESH).is_none(), "too old");
    }

    #[test]
    fn a_full_cache_drops_dead_views_first() {
        let cache = JobViews::default();
        let t0 = Instant::now();
        for id in 0..CAPACITY as i64 {
            cache.put(id.to_string(), 1, t0, Bytes::from_static(b"old"));
        }
        cache.put("-1".into(), 2, t0, Bytes::from_static(b"new"));
        assert!(cache.get("-1", 2, t0).is_some());
        assert_eq!(cache.lock().map.len(), 1);
    }

    #[test]
    fn the_cache_holds_a_bounded_number_of_bytes() {
        let cache = JobViews::default();
        let t0 = Instant::now();
        let big = Bytes::from(vec![b' '; BYTES / 16]);
        for id in 0..CAPACITY as i64 {
            cache.put(id.to_string(), 1, t0, big.clone());
            assert!(cache.lock().bytes <= BYTES);
        }
        let views = cache.lock();
        assert!(views.map.len() <= 16, "{} views", views.map.len());
        assert_eq!(
            views.bytes,
            views.map.values().map(|v| v.body.len()).sum::<usize>()
        );
        drop(views);
        cache.put("-1".into(), 1, t0, Bytes::from(vec![b' '; BYTES / 16 + 1]));
        assert!(cache.get("-1", 1, t0).is_none(), "too large to keep");
    }
}
