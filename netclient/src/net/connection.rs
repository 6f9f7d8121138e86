//! The client's tokio + quinn shell: connects with the pinned fingerprint (found automatically
//! for a server on this machine), opens the control stream, moves bytes between the QUIC
//! connection and the `ClientSession`, and after a drop reconnects with exponential backoff
//! (not after a refusal that retrying cannot fix: version mismatch, kick, protocol violation,
//! or the player quitting).
//!
//! The session lives behind a mutex shared with the application: the app sends inputs and
//! reads interpolated entities through `NetClient`, the driver task does the I/O. Time is
//! `Instant` since the client started, passed into the session.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use engine_protocol::messages::{ClientCommand, DisconnectReason, Fingerprint, Welcome};
use thiserror::Error;
use tokio::sync::Notify;

use super::interp::InterpolatedEntity;
use super::session::{ClientEvent, ClientSession, SessionConfig};
use super::tls::{PinError, client_config, local_fingerprint, rendezvous_dir};

/// Reconnect timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Backoff {
    pub initial: Duration,
    pub max: Duration,
    /// Give up after this many failed attempts in a row (None: never).
    pub max_attempts: Option<u32>,
}

impl Default for Backoff {
    fn default() -> Self {
        Self {
            initial: Duration::from_millis(200),
            max: Duration::from_secs(5),
            max_attempts: None,
        }
    }
}

impl Backoff {
    /// Wait before attempt `n` (1-based) after a failure: initial × 2^(n−1), capped.
    pub fn delay(&self, n: u32) -> Duration {
        let f = 2u32.saturating_pow(n.saturating_sub(1).min(16));
        self.initial.saturating_mul(f).min(self.max)
    }
}

/// How to reach the server.
#[derive(Debug, Clone)]
pub struct ConnectConfig {
    pub server: SocketAddr,
    /// The server certificate's SHA-256; `None` reads the local rendezvous file for the port.
    pub fingerprint: Option<Fingerprint>,
    /// Where to look for the rendezvous file (default: `tls::rendezvous_dir()`).
    pub rendezvous: Option<std::path::PathBuf>,
    pub session: SessionConfig,
    pub backoff: Backoff,
    /// Reconnect after a drop.
    pub reconnect: bool,
    pub connect_timeout: Duration,
}

impl ConnectConfig {
    pub fn new(server: SocketAddr) -> Self {
        Self {
            server,
            fingerprint: None,
            rendezvous: None,
            session: SessionConfig::default(),
            backoff: Backoff::default(),
            reconnect: true,
            connect_timeout: Duration::from_secs(5),
        }
    }
}

#[derive(Debug, Error)]
pub enum ConnectError {
    #[error(transparent)]
    Pin(#[from] PinError),
    #[error("cannot open a UDP socket: {0}")]
    Socket(std::io::Error),
    #[error("no tokio runtime: {0}")]
    Runtime(String),
    #[error("connection to {server} ended: {reason}")]
    Closed {
        server: SocketAddr,
        reason: DisconnectReason,
    },
    #[error("not joined within {0:?}")]
    Timeout(Duration),
}

/// Where the connection stands.
#[derive(Debug, Clone, PartialEq)]
pub enum ConnectionStatus {
    Connecting {
        attempt: u32,
    },
    Connected,
    /// Dropped; trying again after `delay`.
    Reconnecting {
        attempt: u32,
        delay: Duration,
        last: String,
    },
    /// Done: no more attempts.
    Closed {
        reason: DisconnectReason,
    },
}

#[derive(Debug)]
struct Inner {
    session: ClientSession,
    status: ConnectionStatus,
    /// Connections made so far (1 after the first join).
    connections: u32,
    quit: bool,
    /// Set by `leave_for`: after this connection ends, wait this long and connect again.
    rejoin_after: Option<Duration>,
    /// Events of every connection, drained by the application.
    events: Vec<ClientEvent>,
    /// Why each connection ended.
    drops: Vec<DisconnectReason>,
}

#[derive(Debug)]
struct Shared {
    inner: Mutex<Inner>,
    wake: Notify,
    start: Instant,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn now(&self) -> Duration {
        self.start.elapsed()
    }
}

/// A connected (or reconnecting) client.
#[derive(Debug)]
pub struct NetClient {
    shared: Arc<Shared>,
    task: tokio::task::JoinHandle<()>,
    server: SocketAddr,
}

fn transport(idle: Duration) -> quinn::TransportConfig {
    let mut t = quinn::TransportConfig::default();
    t.max_idle_timeout(quinn::IdleTimeout::try_from(idle).ok());
    t.keep_alive_interval(Some(Duration::from_secs(1)));
    t.max_concurrent_bidi_streams(quinn::VarInt::from_u32(0));
    t.max_concurrent_uni_streams(quinn::VarInt::from_u32(0));
    t.datagram_receive_buffer_size(Some(1 << 20));
    t
}

impl NetClient {
    /// Starts connecting in the background on the current tokio runtime. Fails only when
    /// nothing could ever work (no fingerprint, no socket); connection problems show in
    /// `status()` and are retried.
    pub fn start(config: ConnectConfig) -> Result<Self, ConnectError> {
        let handle = tokio::runtime::Handle::try_current()
            .map_err(|e| ConnectError::Runtime(e.to_string()))?;
        let pin = match config.fingerprint {
            Some(f) => f,
            None => {
                let dir = config.rendezvous.clone().unwrap_or_else(rendezvous_dir);
                local_fingerprint(&dir, config.server.port())?
            }
        };
        let client_cfg = client_config(pin, transport(config.session.idle_timeout))?;
        let bind: SocketAddr = if config.server.is_ipv6() {
            "[::]:0".parse().unwrap_or(SocketAddr::from(([0u16; 8], 0)))
        } else {
            SocketAddr::from(([0, 0, 0, 0], 0))
        };
        let mut endpoint = {
            let _g = handle.enter();
            quinn::Endpoint::client(bind).map_err(ConnectError::Socket)?
        };
        endpoint.set_default_client_config(client_cfg);
        let start = Instant::now();
        let shared = Arc::new(Shared {
            inner: Mutex::new(Inner {
                session: ClientSession::new(Duration::ZERO, config.session.clone()),
                status: ConnectionStatus::Connecting { attempt: 1 },
                connections: 0,
                quit: false,
                rejoin_after: None,
                events: Vec::new(),
                drops: Vec::new(),
            }),
            wake: Notify::new(),
            start,
        });
        let server = config.server;
        let task = handle.spawn(drive(endpoint, config, shared.clone()));
        Ok(Self {
            shared,
            task,
            server,
        })
    }

    pub fn server(&self) -> SocketAddr {
        self.server
    }

    /// Time since this client started (the clock its session runs on).
    pub fn now(&self) -> Duration {
        self.shared.now()
    }

    pub fn status(&self) -> ConnectionStatus {
        self.shared.lock().status.clone()
    }

    /// Connections made so far (a reconnect adds one).
    pub fn connections(&self) -> u32 {
        self.shared.lock().connections
    }

    /// Why earlier connections ended, oldest first.
    pub fn drops(&self) -> Vec<DisconnectReason> {
        self.shared.lock().drops.clone()
    }

    /// Runs `f` on the current session (briefly: the driver waits meanwhile).
    pub fn with_session<R>(&self, f: impl FnOnce(&mut ClientSession) -> R) -> R {
        let r = f(&mut self.shared.lock().session);
        self.shared.wake.notify_one();
        r
    }

    /// Sends one input frame (one per server tick), stamped with the tick drawn now; returns
    /// its sequence number.
    pub fn send_input(&self, commands: &[ClientCommand]) -> Option<u32> {
        let now = self.now();
        self.with_session(|s| s.send_input(now, commands))
    }

    /// A spectator's camera position (see `ClientSession::send_camera`).
    pub fn send_camera(&self, position: glam::Vec3) {
        self.with_session(|s| s.send_camera(position));
    }

    /// The player's newest exact state since the last call (prediction).
    pub fn take_own_state(&self) -> Option<engine_protocol::messages::OwnState> {
        self.with_session(|s| s.take_own_state())
    }

    /// Every entity as it should be drawn now.
    pub fn entities(&self, out: &mut Vec<InterpolatedEntity>) -> Option<f64> {
        let now = self.now();
        self.with_session(|s| s.entities(now, out))
    }

    /// Takes the events received since the last call (across reconnects).
    pub fn take_events(&self) -> Vec<ClientEvent> {
        let mut inner = self.shared.lock();
        let Inner {
            session, events, ..
        } = &mut *inner;
        while let Some(e) = session.poll_event() {
            events.push(e);
        }
        std::mem::take(events)
    }

    /// Waits (polling every few milliseconds) until the session is in game.
    pub async fn wait_joined(&self, timeout: Duration) -> Result<Welcome, ConnectError> {
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            {
                let inner = self.shared.lock();
                if let Some(w) = inner.session.welcome()
                    && inner.status == ConnectionStatus::Connected
                {
                    return Ok(w.clone());
                }
                if let ConnectionStatus::Closed { reason } = &inner.status {
                    return Err(ConnectError::Closed {
                        server: self.server,
                        reason: reason.clone(),
                    });
                }
            }
            if tokio::time::Instant::now() >= deadline {
                return Err(ConnectError::Timeout(timeout));
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    /// Waits until the connection count reaches `n` and it is in game (after a reconnect).
    pub async fn wait_connections(&self, n: u32, timeout: Duration) -> Result<(), ConnectError> {
        let deadline = tokio::time::Instant::now() + timeout;
        while tokio::time::Instant::now() < deadline {
            if self.connections() >= n && self.status() == ConnectionStatus::Connected {
                return Ok(());
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        Err(ConnectError::Timeout(timeout))
    }

    /// Leaves the game (`ClientQuit`, as a player closing the client would) and joins again
    /// `away` later as a new player: the churn of soak runs. Ignored while not connected.
    pub fn leave_for(&self, away: Duration) {
        {
            let mut inner = self.shared.lock();
            if inner.quit || inner.status != ConnectionStatus::Connected {
                return;
            }
            inner.rejoin_after = Some(away);
            inner.session.close(DisconnectReason::ClientQuit);
        }
        self.shared.wake.notify_one();
    }

    /// Says goodbye (`ClientQuit`), waits up to a second for it to go out, stops reconnecting.
    /// Events (the final `Closed`) can still be taken afterwards.
    pub async fn close(&mut self) {
        {
            let mut inner = self.shared.lock();
            inner.quit = true;
            inner.session.close(DisconnectReason::ClientQuit);
        }
        self.shared.wake.notify_one();
        let _ = tokio::time::timeout(Duration::from_secs(1), &mut self.task).await;
    }
}

impl Drop for NetClient {
    fn drop(&mut self) {
        self.task.abort();
    }
}

fn retry_reason(reason: &DisconnectReason) -> bool {
    reason.retryable()
}

async fn drive(endpoint: quinn::Endpoint, config: ConnectConfig, shared: Arc<Shared>) {
    let mut attempt = 1u32;
    loop {
        {
            let mut inner = shared.lock();
            if inner.quit {
                break;
            }
            inner.status = ConnectionStatus::Connecting { attempt };
        }
        let reason = match connect_once(&endpoint, &config, &shared).await {
            Ok(reason) => {
                attempt = 1;
                reason
            }
            Err(reason) => reason,
        };
        let rejoin = {
            let mut inner = shared.lock();
            match inner.rejoin_after.take() {
                Some(away) if !inner.quit => {
                    inner.drops.push(reason.clone());
                    inner.status = ConnectionStatus::Reconnecting {
                        attempt: 1,
                        delay: away,
                        last: reason.to_string(),
                    };
                    Some(away)
                }
                _ => None,
            }
        };
        if let Some(away) = rejoin {
            tokio::time::sleep(away).await;
            attempt = 1;
            continue;
        }
        let give_up = {
            let mut inner = shared.lock();
            inner.drops.push(reason.clone());
            let quit = inner.quit;
            let attempts_left = config.backoff.max_attempts.is_none_or(|m| attempt < m);
            if quit || !config.reconnect || !retry_reason(&reason) || !attempts_left {
                inner.status = ConnectionStatus::Closed {
                    reason: reason.clone(),
                };
                true
            } else {
                inner.status = ConnectionStatus::Reconnecting {
                    attempt,
                    delay: config.backoff.delay(attempt),
                    last: reason.to_string(),
                };
                false
            }
        };
        if give_up {
            break;
        }
        tokio::time::sleep(config.backoff.delay(attempt)).await;
        attempt += 1;
    }
    endpoint.wait_idle().await;
}

fn transport_reason(e: &quinn::ConnectionError) -> DisconnectReason {
    match e {
        quinn::ConnectionError::ApplicationClosed(c) => DisconnectReason::from_close(
            c.error_code.into_inner(),
            &String::from_utf8_lossy(&c.reason),
        ),
        quinn::ConnectionError::TimedOut => DisconnectReason::IdleTimeout,
        quinn::ConnectionError::LocallyClosed => DisconnectReason::ClientQuit,
        quinn::ConnectionError::TransportError(t) => DisconnectReason::ProtocolViolation {
            detail: t.to_string(),
        },
        // The server restarted and forgot us, or is unreachable right now: worth retrying.
        _ => DisconnectReason::ServerShutdown,
    }
}

/// One connection's life. `Ok(reason)` after it was established, `Err(reason)` if it never was.
async fn connect_once(
    endpoint: &quinn::Endpoint,
    config: &ConnectConfig,
    shared: &Arc<Shared>,
) -> Result<DisconnectReason, DisconnectReason> {
    let connecting = endpoint.connect(config.server, "localhost").map_err(|e| {
        DisconnectReason::ProtocolViolation {
            detail: e.to_string(),
        }
    })?;
    let connection = match tokio::time::timeout(config.connect_timeout, connecting).await {
        Ok(Ok(c)) => c,
        Ok(Err(quinn::ConnectionError::TimedOut)) | Err(_) => {
            return Err(DisconnectReason::HandshakeTimeout);
        }
        Ok(Err(quinn::ConnectionError::TransportError(t)))
            if t.to_string().contains("invalid peer certificate") =>
        {
            return Err(DisconnectReason::ProtocolViolation {
                detail: format!(
                    "the server's certificate does not match the pinned fingerprint {} (wrong \
                     server, or its state directory was recreated; use the fingerprint it prints)",
                    pin_of(config)
                ),
            });
        }
        Ok(Err(e)) => return Err(transport_reason(&e)),
    };
    let (mut send, mut recv) = connection
        .open_bi()
        .await
        .map_err(|e| transport_reason(&e))?;
    {
        let mut inner = shared.lock();
        let now = shared.now();
        let Inner {
            session, events, ..
        } = &mut *inner;
        while let Some(e) = session.poll_event() {
            events.push(e);
        }
        *session = ClientSession::new(now, config.session.clone());
    }
    let reader = {
        let shared = shared.clone();
        tokio::spawn(async move {
            let mut buf = vec![0u8; 64 * 1024];
            while let Ok(Some(n)) = recv.read(&mut buf).await {
                let now = shared.now();
                shared.lock().session.handle_stream(now, &buf[..n]);
                shared.wake.notify_one();
            }
        })
    };
    let mut joined = false;
    let reason = loop {
        // Flush what the session wants sent.
        let (stream, datagrams, close, deadline) = {
            let mut inner = shared.lock();
            if !joined && inner.session.phase() == engine_protocol::messages::Phase::InGame {
                joined = true;
                inner.connections += 1;
                inner.status = ConnectionStatus::Connected;
            }
            let s = &mut inner.session;
            let stream = s.poll_stream();
            let datagrams: Vec<Vec<u8>> = std::iter::from_fn(|| s.poll_datagram()).collect();
            (stream, datagrams, s.poll_close(), s.poll_timeout())
        };
        if let Some(b) = stream
            && send.write_all(&b).await.is_err()
        {
            break transport_reason(
                &connection
                    .close_reason()
                    .unwrap_or(quinn::ConnectionError::LocallyClosed),
            );
        }
        for d in datagrams {
            let _ = connection.send_datagram(d.into());
        }
        if let Some(reason) = close {
            let _ = send.finish();
            let by_server = !shared.lock().quit && reason_from_server(&reason);
            if !by_server {
                // Our goodbye: give it a moment to arrive, then close.
                let _ = tokio::time::timeout(Duration::from_millis(300), connection.closed()).await;
            }
            connection.close(
                quinn::VarInt::from_u32(reason.code()),
                reason.to_string().as_bytes(),
            );
            break reason;
        }
        let sleep_until = deadline
            .map(|d| shared.start + d)
            .unwrap_or_else(|| Instant::now() + Duration::from_secs(1));
        tokio::select! {
            d = connection.read_datagram() => match d {
                Ok(bytes) => {
                    let now = shared.now();
                    shared.lock().session.handle_datagram(now, &bytes);
                }
                Err(e) => {
                    let reason = transport_reason(&e);
                    let mut inner = shared.lock();
                    inner.session.handle_transport_closed(reason.clone());
                    let reason = inner.session.close_reason().cloned().unwrap_or(reason);
                    let _ = inner.session.poll_close();
                    break reason;
                }
            },
            _ = shared.wake.notified() => {}
            _ = tokio::time::sleep_until(tokio::time::Instant::from_std(sleep_until)) => {
                let now = shared.now();
                shared.lock().session.handle_timeout(now);
            }
        }
    };
    reader.abort();
    if joined { Ok(reason) } else { Err(reason) }
}

fn pin_of(config: &ConnectConfig) -> String {
    config.fingerprint.map_or_else(
        || "from the local rendezvous file".into(),
        |f| f.to_string(),
    )
}

/// Reasons only the server gives (the session closed because the server said so).
fn reason_from_server(r: &DisconnectReason) -> bool {
    matches!(
        r,
        DisconnectReason::ServerShutdown
            | DisconnectReason::ServerFull { .. }
            | DisconnectReason::VersionMismatch { .. }
            | DisconnectReason::Kicked { .. }
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_up_to_the_cap() {
        let b = Backoff::default();
        let ms = |n| b.delay(n).as_millis();
        assert_eq!((ms(1), ms(2), ms(3), ms(4)), (200, 400, 800, 1600));
        assert_eq!(ms(6), 5000);
        assert_eq!(ms(1000), 5000);
    }

    #[test]
    fn only_retryable_reasons_are_retried() {
        assert!(retry_reason(&DisconnectReason::ServerShutdown));
        assert!(retry_reason(&DisconnectReason::ServerFull {
            max_clients: 4
        }));
        assert!(!retry_reason(&DisconnectReason::VersionMismatch {
            server: 1,
            client: 2
        }));
        assert!(!retry_reason(&DisconnectReason::ClientQuit));
    }
}
