//! A rate limit on failed authentication, per client address.
//!
//! Every address has a bucket of `--auth-failures-per-minute` failures that refills at that
//! rate. A request that fails authentication (401) takes one; once the bucket is empty, such
//! requests are answered 429 with `Retry-After` instead, are not written to the audit log one by
//! one, and the burst is logged once when it starts and once, with its count, when it ends. A
//! request with a valid token is never limited, so a client guessing tokens from behind the
//! same proxy as everyone else locks out only itself. IPv6 addresses share a bucket per /64,
//! which is what one host usually holds.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Addresses tracked at once; past it, the idle ones are forgotten first.
const TRACKED_CAP: usize = 10_000;

/// What the limiter says of one failed authentication.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Within the allowance: answer 401 (and audit it as usual).
    Allow,
    /// The first refusal of a burst: answer 429 and write one record of the burst.
    BurstStarts { retry_after_secs: u64 },
    /// A later refusal of the same burst: answer 429, write nothing.
    Limited { retry_after_secs: u64 },
}

#[derive(Debug)]
struct Bucket {
    tokens: f64,
    at: Instant,
    /// While limited: when the burst started and how many requests it refused.
    burst: Option<(Instant, u64)>,
}

/// The buckets, shared by every request of one server.
#[derive(Debug)]
pub struct AuthLimiter {
    /// Failures allowed per minute, and the burst size (0: no limit).
    per_minute: u32,
    buckets: Mutex<HashMap<IpAddr, Bucket>>,
}

impl AuthLimiter {
    pub fn new(per_minute: u32) -> Self {
        AuthLimiter {
            per_minute,
            buckets: Mutex::new(HashMap::new()),
        }
    }

    /// Counts one failed authentication from `addr` at `now`.
    pub fn failed(&self, addr: IpAddr, now: Instant) -> Verdict {
        if self.per_minute == 0 {
            return Verdict::Allow;
        }
        let cap = f64::from(self.per_minute);
        let rate = cap / 60.0;
        let mut buckets = self.buckets.lock().unwrap_or_else(|e| e.into_inner());
        if buckets.len() >= TRACKED_CAP && !buckets.contains_key(&client_key(addr)) {
            forget_idle(&mut buckets, now, cap / rate);
        }
        let b = buckets.entry(client_key(addr)).or_insert(Bucket {
            tokens: cap,
            at: now,
            burst: None,
        });
        b.tokens = (b.tokens + now.saturating_duration_since(b.at).as_secs_f64() * rate).min(cap);
        b.at = now;
        if b.tokens >= 1.0 {
            b.tokens -= 1.0;
            if let Some((since, refused)) = b.burst.take() {
                tracing::warn!(client = %client_key(addr), refused,
                    seconds = now.saturating_duration_since(since).as_secs(),
                    "a burst of failed authentications ended");
            }
            return Verdict::Allow;
        }
        let retry_after_secs = ((1.0 - b.tokens) / rate).ceil().max(1.0) as u64;
        match &mut b.burst {
            Some((_, refused)) => {
                *refused += 1;
                Verdict::Limited { retry_after_secs }
            }
            None => {
                b.burst = Some((now, 1));
                tracing::warn!(client = %client_key(addr), per_minute = self.per_minute,
                    "too many failed authentications: answering 429 until the rate falls");
                Verdict::BurstStarts { retry_after_secs }
            }
        }
    }
}

/// A client's key: the address, or an IPv6 address's /64 (what one host usually holds).
pub fn client_key(addr: IpAddr) -> IpAddr {
    match addr {
        IpAddr::V6(v6) if v6.to_ipv4_mapped().is_none() => {
            let s = v6.segments();
            IpAddr::V6(std::net::Ipv6Addr::new(s[0], s[1], s[2], s[3], 0, 0, 0, 0))
        }
        IpAddr::V6(v6) => IpAddr::V4(
            v6.to_ipv4_mapped()
                .unwrap_or(std::net::Ipv4Addr::UNSPECIFIED),
        ),
        v4 => v4,
    }
}

/// Drops the buckets that have refilled (idle for `refill_secs`); if every one is busy, the
/// ones not in a burst.
fn forget_idle(buckets: &mut HashMap<IpAddr, Bucket>, now: Instant, refill_secs: f64) {
    let idle = Duration::from_secs_f64(refill_secs);
    buckets.retain(|_, b| now.saturating_duration_since(b.at) < idle);
    if buckets.len() >= TRACKED_CAP {
        buckets.retain(|_, b| b.burst.is_some());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ip(s: &str) -> IpAddr {
        s.parse().unwrap()
    }

    #[test]
    fn an_address_gets_its_allowance_then_one_burst_record_then_silence() {
        let l = AuthLimiter::new(6);
        let t0 = Instant::now();
        for _ in 0..6 {
            assert_eq!(l.failed(ip("10.0.0.1"), t0), Verdict::Allow);
        }
        assert_eq!(
            l.failed(ip("10.0.0.1"), t0),
            Verdict::BurstStarts {
                retry_after_secs: 10
            }
        );
        assert_eq!(
            l.failed(ip("10.0.0.1"), t0 + Duration::from_secs(5)),
            Verdict::Limited {
                retry_after_secs: 5
            }
        );
        // Another address is not affected.
        assert_eq!(l.failed(ip("10.0.0.2"), t0), Verdict::Allow);
        // After the refill time one failure is allowed again, and the burst is over.
        assert_eq!(
            l.failed(ip("10.0.0.1"), t0 + Duration::from_secs(11)),
            Verdict::Allow
        );
        assert!(matches!(
            l.failed(ip("10.0.0.1"), t0 + Duration::from_secs(11)),
            Verdict::BurstStarts { .. }
        ));
    }

    #[test]
    fn ipv6_hosts_share_a_bucket_per_64_and_mapped_v4_is_v4() {
        let l = AuthLimiter::new(1);
        let t0 = Instant::now();
        assert_eq!(l.failed(ip("2001:db8::1"), t0), Verdict::Allow);
        assert!(matches!(
            l.failed(ip("2001:db8::ffff:2"), t0),
            Verdict::BurstStarts { .. }
        ));
        assert_eq!(l.failed(ip("2001:db8:0:1::1"), t0), Verdict::Allow);
        assert_eq!(l.failed(ip("192.0.2.7"), t0), Verdict::Allow);
        assert!(matches!(
            l.failed(ip("::ffff:192.0.2.7"), t0),
            Verdict::BurstStarts { .. }
        ));
    }

    #[test]
    fn zero_means_no_limit() {
        let l = AuthLimiter::new(0);
        let t0 = Instant::now();
        assert!((0..1000).all(|_| l.failed(ip("10.0.0.1"), t0) == Verdict::Allow));
    }
}
