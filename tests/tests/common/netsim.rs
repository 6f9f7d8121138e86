//! Deterministic in-memory network for the session and replication tests: the server's `Host`
//! and any number of `ClientSession`s joined by simulated links with latency, jitter (which
//! reorders datagrams), loss and a seeded RNG, all on a virtual clock advanced in 1 ms steps —
//! no sockets, no sleeps, the same run every time.
//!
//! Datagrams may be lost or reordered; stream bytes are reliable and ordered, and a "lost"
//! stream chunk arrives one retransmission (≈ RTT) late, holding back what follows (head-of-
//! line blocking), as QUIC would.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::time::Duration;

use engine_client::net::{ClientSession, SessionConfig};
use engine_protocol::messages::ClientCommand;
use engine_server::net::host::{ConnId, Host, Transmit};

/// One direction of a link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    pub latency: Duration,
    /// Each datagram gets a uniform extra delay in [−jitter, +jitter] (clamped at zero delay).
    pub jitter: Duration,
    /// Probability a datagram is dropped (stream chunks are delayed by a retransmission).
    pub loss: f64,
    /// Extra delay of stream bytes over datagrams (a congested or retransmitting stream).
    pub stream_delay: Duration,
}

impl LinkConfig {
    pub fn perfect(latency_ms: u64) -> Self {
        Self {
            latency: Duration::from_millis(latency_ms),
            jitter: Duration::ZERO,
            loss: 0.0,
            stream_delay: Duration::ZERO,
        }
    }
}

/// Seeded xorshift.
#[derive(Debug, Clone)]
pub struct SimRng(u64);

impl SimRng {
    pub fn new(seed: u64) -> Self {
        Self(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    pub fn f64(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[derive(Debug)]
enum Packet {
    Stream(Vec<u8>),
    Datagram(Vec<u8>),
    Close,
}

#[derive(Debug)]
struct Link {
    config: LinkConfig,
    rng: SimRng,
    /// (deliver at µs, order) → packet.
    queue: BTreeMap<(u64, u64), Packet>,
    order: u64,
    last_stream_at: u64,
    pub datagrams_lost: u64,
}

impl Link {
    fn new(config: LinkConfig, seed: u64) -> Self {
        Self {
            config,
            rng: SimRng::new(seed),
            queue: BTreeMap::new(),
            order: 0,
            last_stream_at: 0,
            datagrams_lost: 0,
        }
    }

    fn delay(&mut self) -> u64 {
        let j = self.config.jitter.as_micros() as f64 * (self.rng.f64() * 2.0 - 1.0);
        (self.config.latency.as_micros() as f64 + j).max(0.0) as u64
    }

    fn send(&mut self, now: Duration, p: Packet) {
        let now = now.as_micros() as u64;
        let at = match &p {
            Packet::Datagram(_) => {
                if self.rng.f64() < self.config.loss {
                    self.datagrams_lost += 1;
                    return;
                }
                now + self.delay()
            }
            Packet::Stream(_) | Packet::Close => {
                let mut at =
                    now + (self.config.latency + self.config.stream_delay).as_micros() as u64;
                if self.rng.f64() < self.config.loss {
                    // Retransmitted after about one round trip.
                    at += 2 * self.config.latency.as_micros() as u64 + 10_000;
                }
                at = at.max(self.last_stream_at);
                self.last_stream_at = at;
                at
            }
        };
        self.order += 1;
        self.queue.insert((at, self.order), p);
    }

    fn due(&mut self, now: Duration) -> Vec<Packet> {
        let now = now.as_micros() as u64;
        let mut out = Vec::new();
        while let Some(entry) = self.queue.first_entry() {
            if entry.key().0 > now {
                break;
            }
            out.push(entry.remove());
        }
        out
    }
}

/// Runs a client's own loop every millisecond (its input pacing, prediction, ...); a client
/// with a driver sends no inputs of its own.
pub struct Driver(pub DriverFn);

/// What a driver runs: the virtual time and the client's session.
pub type DriverFn = Box<dyn FnMut(Duration, &mut ClientSession)>;

impl std::fmt::Debug for Driver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Driver")
    }
}

/// A client in the simulation.
#[derive(Debug)]
pub struct SimClient {
    pub conn: ConnId,
    pub session: ClientSession,
    up: Link,
    down: Link,
    /// Commands sent every client tick.
    pub commands: Vec<ClientCommand>,
    /// Whether it sends inputs at all.
    pub sending: bool,
    /// Whether the transport is gone.
    pub gone: bool,
    /// Drops everything it would send (a client that went silent).
    pub mute: bool,
    pub driver: Option<Driver>,
}

/// Server host plus clients on a virtual clock.
#[derive(Debug)]
pub struct Net {
    pub host: Host,
    pub clients: Vec<SimClient>,
    pub now: Duration,
    tick: Duration,
    next_tick: Duration,
    next_conn: ConnId,
    seed: u64,
    /// Called after every server tick with the host (for recording server state).
    pub ticks: u64,
}

impl Net {
    pub fn new(host: Host, seed: u64) -> Self {
        let rate = host.world().config.tick_rate;
        let tick = Duration::from_secs_f64(1.0 / rate as f64);
        Self {
            host,
            clients: Vec::new(),
            now: Duration::ZERO,
            tick,
            next_tick: tick,
            next_conn: 1,
            seed,
            ticks: 0,
        }
    }

    /// Connects a client over links with these settings; returns its index.
    pub fn connect(&mut self, config: SessionConfig, up: LinkConfig, down: LinkConfig) -> usize {
        let conn = self.next_conn;
        self.next_conn += 1;
        self.host.handle_connect(conn, self.now);
        let s = self.seed.wrapping_add(conn * 1000);
        self.clients.push(SimClient {
            conn,
            session: ClientSession::new(self.now, config),
            up: Link::new(up, s),
            down: Link::new(down, s + 1),
            commands: Vec::new(),
            sending: true,
            gone: false,
            mute: false,
            driver: None,
        });
        self.clients.len() - 1
    }

    /// Advances the virtual clock by `d` in 1 ms steps, running server ticks when due.
    /// `on_tick` sees the host after each server tick.
    pub fn run(&mut self, d: Duration, mut on_tick: impl FnMut(&Host, Duration)) {
        let end = self.now + d;
        while self.now < end {
            self.now += Duration::from_millis(1);
            let now = self.now;
            // Deliveries.
            for c in &mut self.clients {
                for p in c.up.due(now) {
                    match p {
                        Packet::Stream(b) => self.host.handle_stream(c.conn, now, &b),
                        Packet::Datagram(b) => self.host.handle_datagram(c.conn, now, &b),
                        Packet::Close => {
                            let reason =
                                c.session.close_reason().cloned().unwrap_or(
                                    engine_protocol::messages::DisconnectReason::ClientQuit,
                                );
                            self.host.handle_disconnect(c.conn, now, reason);
                        }
                    }
                }
                for p in c.down.due(now) {
                    match p {
                        Packet::Stream(b) => c.session.handle_stream(now, &b),
                        Packet::Datagram(b) => c.session.handle_datagram(now, &b),
                        Packet::Close => {
                            let r = engine_protocol::messages::DisconnectReason::ServerShutdown;
                            c.session.handle_transport_closed(r);
                            c.gone = true;
                        }
                    }
                }
            }
            for c in &mut self.clients {
                if let (Some(d), false) = (&mut c.driver, c.gone) {
                    (d.0)(now, &mut c.session);
                }
            }
            // Server tick.
            if now >= self.next_tick {
                self.next_tick += self.tick;
                // Clients send their input for this tick just before it.
                for c in &mut self.clients {
                    if c.sending && !c.gone && c.driver.is_none() {
                        c.session.send_input(now, &c.commands);
                    }
                    c.session.handle_timeout(now);
                }
                self.host.step(now);
                self.ticks += 1;
                on_tick(&self.host, now);
            } else {
                self.host.handle_timeout(now);
                for c in &mut self.clients {
                    c.session.handle_timeout(now);
                }
            }
            // Outputs.
            while let Some(t) = self.host.poll_transmit() {
                let (conn, p) = match t {
                    Transmit::Stream { conn, bytes } => (conn, Packet::Stream(bytes)),
                    Transmit::Datagram { conn, bytes } => (conn, Packet::Datagram(bytes)),
                    Transmit::Close { conn, .. } => (conn, Packet::Close),
                };
                if let Some(c) = self.clients.iter_mut().find(|c| c.conn == conn) {
                    c.down.send(now, p);
                }
            }
            for c in &mut self.clients {
                if c.gone {
                    continue;
                }
                if let Some(b) = c.session.poll_stream()
                    && !c.mute
                {
                    c.up.send(now, Packet::Stream(b));
                }
                while let Some(d) = c.session.poll_datagram() {
                    if !c.mute {
                        c.up.send(now, Packet::Datagram(d));
                    }
                }
                if c.session.poll_close().is_some() {
                    c.up.send(now, Packet::Close);
                }
            }
        }
    }

    pub fn lost_datagrams(&self, i: usize) -> (u64, u64) {
        (
            self.clients[i].up.datagrams_lost,
            self.clients[i].down.datagrams_lost,
        )
    }
}
