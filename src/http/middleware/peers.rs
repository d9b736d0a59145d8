//! Each client address's share of the connection slots, and refusals logged per burst.
//!
//! The accept loop gives every connection one of `--max-connections` slots; a client that only
//! opens connections and sends half a header (slowloris) would otherwise hold all of them until
//! the header timer fires, and keep doing so while it reopens them. Each address (an IPv6
//! address per /64, as for the failed-authentication limit) may hold at most
//! `--max-connections-per-client` of them at once; one more is answered 503 and closed, and the
//! other clients keep their share.

use super::auth_limit::client_key;
use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The open connections of every address.
#[derive(Debug)]
pub struct PeerShare {
    cap: usize,
    open: Mutex<HashMap<IpAddr, usize>>,
}

/// One connection's hold on its address's share; given back when dropped.
#[derive(Debug)]
pub struct PeerSlot {
    share: Arc<PeerShare>,
    key: IpAddr,
}

impl PeerShare {
    /// `cap` connections per address (0: no per-address cap).
    pub fn new(cap: usize) -> Arc<Self> {
        Arc::new(PeerShare {
            cap,
            open: Mutex::new(HashMap::new()),
        })
    }

    /// A slot for one more connection from `addr`, or `None` when it holds its share.
    pub fn take(self: &Arc<Self>, addr: IpAddr) -> Option<PeerSlot> {
        let key = client_key(addr);
        let mut open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        let n = open.entry(key).or_insert(0);
        if self.cap > 0 && *n >= self.cap {
            return None;
        }
        *n += 1;
        Some(PeerSlot {
            share: self.clone(),
            key,
        })
    }

    /// Connections `addr` holds now.
    pub fn held(&self, addr: IpAddr) -> usize {
        let open = self.open.lock().unwrap_or_else(|e| e.into_inner());
        open.get(&client_key(addr)).copied().unwrap_or(0)
    }
}

impl Drop for PeerSlot {
    fn drop(&mut self) {
        let mut open = self.share.open.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(n) = open.get_mut(&self.key) {
            *n -= 1;
            if *n == 0 {
                open.remove(&self.key);
            }
        }
    }
}

/// Refusals of one kind, logged once per burst: the first, then at most one line a `window`
/// with the number refused since.
#[derive(Debug)]
pub struct BurstLog {
    what: &'static str,
    window: Duration,
    state: Mutex<(Option<Instant>, u64)>,
}

impl BurstLog {
    pub fn new(what: &'static str, window: Duration) -> Self {
        BurstLog {
            what,
            window,
            state: Mutex::new((None, 0)),
        }
    }

    /// Counts one refusal (of `peer`), and logs when a line is due; true when it logged.
    pub fn refused(&self, peer: IpAddr, now: Instant) -> bool {
        let mut s = self.state.lock().unwrap_or_else(|e| e.into_inner());
        s.1 += 1;
        let due =
            s.0.is_none_or(|at| now.saturating_duration_since(at) >= self.window);
        if due {
            tracing::warn!(%peer, refused = s.1, window_secs = self.window.as_secs(),
                "{}: connections refused with 503 (one line per burst)", self.what);
            *s = (Some(now), 0);
        }
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ip(s: &str) -> IpAddr {
        s.parse().unwrap()
    }

    #[test]
    fn an_address_holds_its_share_and_gives_it_back() {
        let share = PeerShare::new(2);
        let a = share.take(ip("10.0.0.1")).unwrap();
        let _b = share.take(ip("10.0.0.1")).unwrap();
        assert!(share.take(ip("10.0.0.1")).is_none());
        assert!(share.take(ip("10.0.0.2")).is_some());
        drop(a);
        assert_eq!(share.held(ip("10.0.0.1")), 1);
        assert!(share.take(ip("10.0.0.1")).is_some());
    }

    #[test]
    fn a_burst_of_refusals_is_one_line_a_window() {
        let log = BurstLog::new("test", Duration::from_secs(10));
        let t0 = Instant::now();
        let logged: Vec<bool> = (0..100)
            .map(|i| log.refused(ip("10.0.0.1"), t0 + Duration::from_millis(i * 150)))
            .collect();
        // 100 refusals over 15 s: a line at 0 s and one at 10 s.
        assert_eq!(logged.iter().filter(|l| **l).count(), 2);
    }
}
