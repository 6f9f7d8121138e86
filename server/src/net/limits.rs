//! Limits on what one peer (or a crowd of them) may cost the server, sans-I/O with time passed
//! in: `NetLimits` (the configured values), a `TokenBucket`, the `HandshakeGate` the accept loop
//! asks before any cryptographic work (total and per-IP connection caps, global and per-IP
//! handshake rates) and the per-connection `TrafficLimiter` (client datagrams per second and
//! bytes per second; excess dropped, a client over the limit for long enough disconnected).
//!
//! The endpoint shell (`endpoint.rs`) applies these before anything reaches the tick thread, so
//! a flood costs a counter increment, not a decode, a channel slot or a session's attention.

use std::collections::HashMap;
use std::net::IpAddr;
use std::time::Duration;

use engine_protocol::messages::{MAX_CLIENT_DATAGRAM, MAX_CLIENT_MESSAGE};

/// Most distinct IP addresses the handshake gate tracks; beyond it new addresses are ignored
/// until idle entries expire (bounded memory under a spoofed-source flood).
pub const MAX_TRACKED_IPS: usize = 65_536;

/// The connection and traffic limits (`server.toml` keys of the same names; see PROTOCOL.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetLimits {
    /// Connections (handshaking or in game) from one IP address at once; more are refused.
    pub max_connections_per_ip: u32,
    /// New handshakes per second accepted from all addresses together (token bucket, one
    /// second of burst); excess Initial packets are ignored before any TLS work.
    pub handshakes_per_s: u32,
    /// New handshakes per second accepted from one IP address (token bucket, one second of
    /// burst); excess ignored.
    pub handshakes_per_ip_per_s: u32,
    /// Datagrams per second one client may send (all kinds; one second of burst); excess
    /// dropped unread and counted.
    pub client_messages_per_s: u32,
    /// Bytes per second one client may send on datagrams and its control stream (one second of
    /// burst); excess datagrams dropped, excess stream bytes end the connection.
    pub client_bytes_per_s: u32,
    /// Seconds of continuous excess (drops with no quiet second between them) after which the
    /// client is disconnected with `ProtocolViolation`; 0 only drops.
    pub rate_limit_kick_s: u32,
    /// Longest control-stream message accepted from a client (payload bytes, ≤ the protocol's
    /// `MAX_CLIENT_MESSAGE`); a longer declared length ends the connection.
    pub max_stream_message: usize,
    /// Longest datagram accepted from a client (≤ the protocol's `MAX_CLIENT_DATAGRAM`);
    /// longer ones are dropped unread and counted.
    pub max_datagram: usize,
}

impl Default for NetLimits {
    fn default() -> Self {
        Self {
            max_connections_per_ip: 4,
            handshakes_per_s: 64,
            handshakes_per_ip_per_s: 4,
            client_messages_per_s: 400,
            client_bytes_per_s: 64 * 1024,
            rate_limit_kick_s: 3,
            max_stream_message: MAX_CLIENT_MESSAGE,
            max_datagram: MAX_CLIENT_DATAGRAM,
        }
    }
}

/// A token bucket: `rate` tokens a second up to `cap`, starting full.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TokenBucket {
    rate: f64,
    cap: f64,
    tokens: f64,
    at: Option<Duration>,
}

impl TokenBucket {
    pub fn new(rate: f64, cap: f64) -> Self {
        Self {
            rate,
            cap,
            tokens: cap,
            at: None,
        }
    }

    fn refill(&mut self, now: Duration) {
        if let Some(at) = self.at {
            let dt = now.saturating_sub(at).as_secs_f64();
            self.tokens = (self.tokens + dt * self.rate).min(self.cap);
        }
        self.at = Some(self.at.map_or(now, |at| at.max(now)));
    }

    /// Takes `n` tokens if there are that many.
    pub fn take(&mut self, now: Duration, n: f64) -> bool {
        self.refill(now);
        if self.tokens >= n {
            self.tokens -= n;
            true
        } else {
            false
        }
    }

    /// The share of the capacity available at `now`, 0..=1.
    pub fn level(&mut self, now: Duration) -> f64 {
        self.refill(now);
        if self.cap > 0.0 {
            self.tokens / self.cap
        } else {
            0.0
        }
    }

    /// Whether the bucket would be full at `now` (nothing to remember about it).
    pub fn full_at(&self, now: Duration) -> bool {
        let dt = self
            .at
            .map_or(f64::INFINITY, |at| now.saturating_sub(at).as_secs_f64());
        self.tokens + dt * self.rate >= self.cap
    }
}

/// Why a new connection was turned away.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandshakeRejection {
    /// The server-wide connection cap (refused).
    TooManyConnections,
    /// The per-IP connection cap (refused).
    TooManyFromIp,
    /// The per-IP handshake rate (ignored).
    IpRate,
    /// The global handshake rate (ignored).
    GlobalRate,
    /// Too many distinct addresses tracked (ignored).
    TooManyAddresses,
}

impl HandshakeRejection {
    /// Whether the Initial is refused (the peer hears `CONNECTION_REFUSED`) rather than
    /// ignored (no packet back: nothing to amplify, and a real client retransmits).
    pub fn refuse(self) -> bool {
        matches!(self, Self::TooManyConnections | Self::TooManyFromIp)
    }
}

#[derive(Debug, Clone, Copy)]
struct IpState {
    open: u32,
    bucket: TokenBucket,
}

/// Decides, per incoming Initial, whether to start a handshake. Tracks open connections per
/// address; `release` when a connection admitted here ends.
#[derive(Debug)]
pub struct HandshakeGate {
    limits: NetLimits,
    max_connections: usize,
    open: usize,
    global: TokenBucket,
    ips: HashMap<IpAddr, IpState>,
}

impl HandshakeGate {
    pub fn new(limits: NetLimits, max_connections: usize) -> Self {
        let rate = f64::from(limits.handshakes_per_s.max(1));
        Self {
            limits,
            max_connections,
            open: 0,
            global: TokenBucket::new(rate, rate),
            ips: HashMap::new(),
        }
    }

    /// Connections admitted and not yet released.
    pub fn open(&self) -> usize {
        self.open
    }

    /// Addresses currently remembered.
    pub fn tracked_addresses(&self) -> usize {
        self.ips.len()
    }

    /// Admits (and counts as open) or rejects a new connection from `ip` at `now`. Caps are
    /// checked first, then the address's own rate (so one address flooding cannot spend the
    /// global allowance), then the global rate.
    pub fn admit(&mut self, now: Duration, ip: IpAddr) -> Result<(), HandshakeRejection> {
        if self.open >= self.max_connections {
            return Err(HandshakeRejection::TooManyConnections);
        }
        if !self.ips.contains_key(&ip) && self.ips.len() >= MAX_TRACKED_IPS {
            self.ips.retain(|_, s| s.open > 0 || !s.bucket.full_at(now));
            if self.ips.len() >= MAX_TRACKED_IPS {
                return Err(HandshakeRejection::TooManyAddresses);
            }
        }
        let per_ip = f64::from(self.limits.handshakes_per_ip_per_s.max(1));
        let state = self.ips.entry(ip).or_insert(IpState {
            open: 0,
            bucket: TokenBucket::new(per_ip, per_ip),
        });
        if state.open >= self.limits.max_connections_per_ip {
            return Err(HandshakeRejection::TooManyFromIp);
        }
        if !state.bucket.take(now, 1.0) {
            return Err(HandshakeRejection::IpRate);
        }
        if !self.global.take(now, 1.0) {
            return Err(HandshakeRejection::GlobalRate);
        }
        state.open += 1;
        self.open += 1;
        Ok(())
    }

    /// Whether an Initial from an address not yet validated should first be answered with a
    /// stateless Retry: once half of the global handshake budget is spent. A flood with
    /// spoofed source addresses then costs one small Retry packet each, keeps no state and
    /// never reaches the rate limits, which stay for peers that proved their address.
    pub fn wants_address_validation(&mut self, now: Duration) -> bool {
        self.global.level(now) < 0.5
    }

    /// A connection admitted from `ip` ended.
    pub fn release(&mut self, now: Duration, ip: IpAddr) {
        self.open = self.open.saturating_sub(1);
        if let Some(s) = self.ips.get_mut(&ip) {
            s.open = s.open.saturating_sub(1);
            if s.open == 0 && s.bucket.full_at(now) {
                self.ips.remove(&ip);
            }
        }
    }
}

/// What to do with a client's datagram or stream bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    Pass,
    /// Over the datagram rate: drop it.
    DropRate,
    /// Over the byte rate: drop it.
    DropBytes,
    /// Over a limit for `rate_limit_kick_s` (or stream bytes over the byte rate): disconnect.
    Disconnect,
}

/// Counters of one connection's limiter.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrafficStats {
    pub passed: u64,
    pub dropped_rate: u64,
    pub dropped_bytes: u64,
}

/// One client's datagram and byte rates.
#[derive(Debug, Clone)]
pub struct TrafficLimiter {
    messages: TokenBucket,
    bytes: TokenBucket,
    kick_after: Option<Duration>,
    excess_since: Option<Duration>,
    last_drop: Duration,
    stats: TrafficStats,
}

/// A run of excess ends after this long without a drop.
const QUIET: Duration = Duration::from_secs(1);

impl TrafficLimiter {
    pub fn new(limits: &NetLimits) -> Self {
        let m = f64::from(limits.client_messages_per_s.max(1));
        let b = f64::from(limits.client_bytes_per_s.max(1));
        Self {
            messages: TokenBucket::new(m, m),
            bytes: TokenBucket::new(b, b),
            kick_after: (limits.rate_limit_kick_s > 0)
                .then(|| Duration::from_secs(u64::from(limits.rate_limit_kick_s))),
            excess_since: None,
            last_drop: Duration::ZERO,
            stats: TrafficStats::default(),
        }
    }

    pub fn stats(&self) -> TrafficStats {
        self.stats
    }

    /// A datagram of `len` bytes arrived at `now`.
    pub fn datagram(&mut self, now: Duration, len: usize) -> Verdict {
        if !self.messages.take(now, 1.0) {
            self.stats.dropped_rate += 1;
            return self.excess(now, Verdict::DropRate);
        }
        if !self.bytes.take(now, len as f64) {
            self.stats.dropped_bytes += 1;
            return self.excess(now, Verdict::DropBytes);
        }
        self.stats.passed += 1;
        Verdict::Pass
    }

    /// `len` control-stream bytes arrived at `now`. Reliable bytes cannot be dropped without
    /// losing the framing, so going over the byte rate here disconnects at once.
    pub fn stream(&mut self, now: Duration, len: usize) -> Verdict {
        if self.bytes.take(now, len as f64) {
            self.stats.passed += 1;
            Verdict::Pass
        } else {
            self.stats.dropped_bytes += 1;
            Verdict::Disconnect
        }
    }

    fn excess(&mut self, now: Duration, drop: Verdict) -> Verdict {
        let continuing = self
            .excess_since
            .is_some_and(|_| now.saturating_sub(self.last_drop) <= QUIET);
        if !continuing {
            self.excess_since = Some(now);
        }
        self.last_drop = now;
        match (self.kick_after, self.excess_since) {
            (Some(after), Some(since)) if now.saturating_sub(since) >= after => Verdict::Disconnect,
            _ => drop,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ms(v: u64) -> Duration {
        Duration::from_millis(v)
    }

    fn ip(last: u8) -> IpAddr {
        IpAddr::from([10, 0, 0, last])
    }

    #[test]
    fn address_validation_is_wanted_once_half_the_global_budget_is_spent() {
        let limits = NetLimits {
            handshakes_per_s: 10,
            handshakes_per_ip_per_s: 10,
            max_connections_per_ip: 100,
            ..NetLimits::default()
        };
        let mut g = HandshakeGate::new(limits, 1000);
        assert!(!g.wants_address_validation(ms(0)));
        for i in 0..5 {
            assert!(g.admit(ms(0), ip(i)).is_ok());
        }
        assert!(!g.wants_address_validation(ms(0)), "exactly half left");
        assert!(g.admit(ms(0), ip(9)).is_ok());
        assert!(g.wants_address_validation(ms(0)));
        // The bucket refills at 10/s: 100 ms later one token is back, so it is half full.
        assert!(!g.wants_address_validation(ms(100)));
    }

    #[test]
    fn gate_caps_per_address_and_in_total_then_rates() {
        let limits = NetLimits {
            max_connections_per_ip: 2,
            handshakes_per_s: 5,
            handshakes_per_ip_per_s: 3,
            ..NetLimits::default()
        };
        let mut g = HandshakeGate::new(limits, 3);
        assert_eq!(g.admit(ms(0), ip(1)), Ok(()));
        assert_eq!(g.admit(ms(0), ip(1)), Ok(()));
        assert_eq!(
            g.admit(ms(0), ip(1)),
            Err(HandshakeRejection::TooManyFromIp)
        );
        g.release(ms(0), ip(1));
        // One more from ip 1 uses its third token; the fourth is over its rate.
        assert_eq!(g.admit(ms(0), ip(1)), Ok(()));
        g.release(ms(0), ip(1));
        assert_eq!(g.admit(ms(0), ip(1)), Err(HandshakeRejection::IpRate));
        // Another address: its own bucket, the global one has 2 of 5 left.
        assert_eq!(g.admit(ms(0), ip(2)), Ok(()));
        assert_eq!(g.admit(ms(0), ip(2)), Ok(()));
        assert_eq!(g.open(), 3);
        assert_eq!(
            g.admit(ms(0), ip(3)),
            Err(HandshakeRejection::TooManyConnections)
        );
        g.release(ms(0), ip(2));
        assert_eq!(g.admit(ms(0), ip(3)), Err(HandshakeRejection::GlobalRate));
        // A second later the buckets have refilled.
        assert_eq!(g.admit(ms(1000), ip(3)), Ok(()));
        assert!(!HandshakeRejection::IpRate.refuse());
        assert!(HandshakeRejection::TooManyFromIp.refuse());
    }

    #[test]
    fn gate_forgets_idle_addresses() {
        let mut g = HandshakeGate::new(NetLimits::default(), 100);
        g.admit(ms(0), ip(1)).unwrap();
        assert_eq!(g.tracked_addresses(), 1);
        g.release(ms(5000), ip(1));
        assert_eq!(g.tracked_addresses(), 0, "a full bucket and nothing open");
    }

    #[test]
    fn traffic_drops_the_excess_and_disconnects_when_sustained() {
        let limits = NetLimits {
            client_messages_per_s: 100,
            client_bytes_per_s: 10_000,
            rate_limit_kick_s: 2,
            ..NetLimits::default()
        };
        let mut t = TrafficLimiter::new(&limits);
        // The one-second burst passes, the rest of the instant is dropped.
        let verdicts: Vec<_> = (0..150).map(|_| t.datagram(ms(0), 10)).collect();
        assert_eq!(
            verdicts.iter().filter(|v| **v == Verdict::Pass).count(),
            100
        );
        assert_eq!(t.stats().dropped_rate, 50);
        // Big datagrams hit the byte rate first.
        let mut t = TrafficLimiter::new(&limits);
        let passed = (0..40)
            .filter(|_| t.datagram(ms(0), 500) == Verdict::Pass)
            .count();
        assert_eq!(passed, 20);
        assert_eq!(t.stats().dropped_bytes, 20);
        // 200 a second (twice the limit) for 4 s: the burst lasts about 1 s, then drops, and
        // 2 s of drops disconnect.
        let mut t = TrafficLimiter::new(&limits);
        let mut first_disconnect = None;
        for i in 0..800u64 {
            let now = Duration::from_micros(i * 5000);
            if t.datagram(now, 10) == Verdict::Disconnect && first_disconnect.is_none() {
                first_disconnect = Some(now);
            }
        }
        let at = first_disconnect.expect("sustained excess disconnects");
        assert!(at >= ms(2800) && at <= ms(3200), "{at:?}");
        // Bursts with quiet seconds between them only drop.
        let mut t = TrafficLimiter::new(&limits);
        for burst in 0..5u64 {
            for _ in 0..150 {
                assert_ne!(t.datagram(ms(burst * 2500), 10), Verdict::Disconnect);
            }
        }
    }

    #[test]
    fn stream_bytes_over_the_rate_disconnect() {
        let limits = NetLimits {
            client_bytes_per_s: 1000,
            ..NetLimits::default()
        };
        let mut t = TrafficLimiter::new(&limits);
        assert_eq!(t.stream(ms(0), 900), Verdict::Pass);
        assert_eq!(t.stream(ms(0), 200), Verdict::Disconnect);
    }
}
