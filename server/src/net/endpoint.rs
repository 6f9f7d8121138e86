//! The tokio + quinn shell: binds the UDP endpoint (through a socket wrapper that counts every
//! datagram received), accepts connections (under handshake load an unvalidated address is
//! first sent a stateless Retry; the `HandshakeGate` refuses or ignores an Initial over a
//! connection cap or a handshake rate before any TLS work is done), waits for the
//! client's control stream, then runs one reader task (stream bytes), one datagram task and one
//! writer task per connection, each applying the connection's `TrafficLimiter` before anything
//! is forwarded. It only moves bytes: everything it receives goes to the tick thread as a
//! `NetEvent`, everything the host wants sent arrives through a `ConnHandle`.

use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::Duration;

use engine_protocol::messages::{DisconnectReason, MAX_CLIENT_MESSAGE};
use tokio::sync::mpsc;

use super::host::ConnId;
use super::limits::{HandshakeGate, HandshakeRejection, NetLimits, TrafficLimiter, Verdict};

/// What the network tasks report to the tick thread.
#[derive(Debug)]
pub enum NetEvent {
    Connected {
        conn: ConnId,
        handle: ConnHandle,
    },
    Stream {
        conn: ConnId,
        bytes: Vec<u8>,
    },
    Datagram {
        conn: ConnId,
        bytes: Vec<u8>,
    },
    Lost {
        conn: ConnId,
        reason: DisconnectReason,
    },
}

/// Commands for a connection's writer task.
#[derive(Debug)]
enum WriterCmd {
    Bytes(Vec<u8>),
    Close(DisconnectReason),
}

/// The tick thread's grip on one connection.
#[derive(Debug, Clone)]
pub struct ConnHandle {
    connection: quinn::Connection,
    writer: mpsc::UnboundedSender<WriterCmd>,
    /// Control-stream bytes queued but not yet accepted by the transport.
    backlog: Arc<AtomicUsize>,
    /// The runtime the connection's tasks run on (for the close watchdog).
    runtime: tokio::runtime::Handle,
    linger: Duration,
}

/// Counters of the shell (exported as metrics by `ops::metrics`).
#[derive(Debug, Default)]
pub struct EndpointStats {
    /// UDP datagrams and bytes the endpoint's socket received (before QUIC looks at them: random
    /// bytes, truncated Initials and every real packet alike).
    pub udp_datagrams_in: AtomicU64,
    pub udp_bytes_in: AtomicU64,
    /// Initials refused: the server-wide connection cap.
    pub handshakes_refused: AtomicU64,
    /// Initials refused: the per-IP connection cap.
    pub handshakes_refused_per_ip: AtomicU64,
    /// Initials ignored: the per-IP handshake rate.
    pub handshakes_ignored_ip_rate: AtomicU64,
    /// Initials ignored: the global handshake rate (or the address table is full).
    pub handshakes_ignored_rate: AtomicU64,
    /// Initials from unvalidated addresses answered with a stateless Retry (under handshake
    /// load; spoofed sources never come back).
    pub handshakes_retried: AtomicU64,
    /// Handshakes started that did not produce a control stream (TLS failure, wrong ALPN, a
    /// client refusing our certificate, timeout).
    pub handshakes_failed: AtomicU64,
    /// Connections admitted and not yet ended (a gauge).
    pub connections_open: AtomicU64,
    /// Client datagrams dropped: longer than `max_datagram`.
    pub datagrams_oversized: AtomicU64,
    /// Client datagrams dropped: over `client_messages_per_s`.
    pub datagrams_rate_limited: AtomicU64,
    /// Client datagrams dropped: over `client_bytes_per_s`.
    pub datagrams_byte_limited: AtomicU64,
    /// Connections closed for sustained excess or control-stream bytes over the byte rate.
    pub rate_limit_disconnects: AtomicU64,
    /// Connections that ended with a QUIC transport error (e.g. a stream beyond the limit).
    pub transport_errors: AtomicU64,
    pub datagrams_unsent: AtomicU64,
}

impl EndpointStats {
    /// `(label, count)` of every rejection kind, for the `engine_limit_rejections_total` metric.
    pub fn rejections(&self) -> [(&'static str, u64); 10] {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        [
            ("connections_total", l(&self.handshakes_refused)),
            ("connections_per_ip", l(&self.handshakes_refused_per_ip)),
            ("handshake_rate_per_ip", l(&self.handshakes_ignored_ip_rate)),
            ("handshake_rate", l(&self.handshakes_ignored_rate)),
            ("address_validation_retry", l(&self.handshakes_retried)),
            ("datagram_too_large", l(&self.datagrams_oversized)),
            ("message_rate", l(&self.datagrams_rate_limited)),
            ("byte_rate", l(&self.datagrams_byte_limited)),
            ("rate_disconnect", l(&self.rate_limit_disconnects)),
            ("transport_error", l(&self.transport_errors)),
        ]
    }
}

/// The endpoint's UDP socket with a counter in front of it.
#[derive(Debug)]
struct CountingSocket {
    inner: Arc<dyn quinn::AsyncUdpSocket>,
    stats: Arc<EndpointStats>,
}

impl quinn::AsyncUdpSocket for CountingSocket {
    fn create_io_poller(self: Arc<Self>) -> Pin<Box<dyn quinn::UdpPoller>> {
        self.inner.clone().create_io_poller()
    }

    fn try_send(&self, transmit: &quinn::udp::Transmit) -> std::io::Result<()> {
        self.inner.try_send(transmit)
    }

    fn poll_recv(
        &self,
        cx: &mut Context,
        bufs: &mut [std::io::IoSliceMut<'_>],
        meta: &mut [quinn::udp::RecvMeta],
    ) -> Poll<std::io::Result<usize>> {
        let r = self.inner.poll_recv(cx, bufs, meta);
        if let Poll::Ready(Ok(n)) = &r {
            for m in &meta[..*n] {
                let datagrams = m.len.div_ceil(m.stride.max(1)) as u64;
                self.stats
                    .udp_datagrams_in
                    .fetch_add(datagrams, Ordering::Relaxed);
                self.stats
                    .udp_bytes_in
                    .fetch_add(m.len as u64, Ordering::Relaxed);
            }
        }
        r
    }

    fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.inner.local_addr()
    }

    fn max_transmit_segments(&self) -> usize {
        self.inner.max_transmit_segments()
    }

    fn max_receive_segments(&self) -> usize {
        self.inner.max_receive_segments()
    }

    fn may_fragment(&self) -> bool {
        self.inner.may_fragment()
    }
}

/// Binds the server endpoint on `bind` (inside a tokio runtime) with the counting socket.
pub fn bind_server(
    server: quinn::ServerConfig,
    bind: SocketAddr,
    stats: Arc<EndpointStats>,
) -> std::io::Result<quinn::Endpoint> {
    let socket = std::net::UdpSocket::bind(bind)?;
    let runtime: Arc<dyn quinn::Runtime> = Arc::new(quinn::TokioRuntime);
    let inner = runtime.wrap_udp_socket(socket)?;
    let socket = Arc::new(CountingSocket { inner, stats });
    quinn::Endpoint::new_with_abstract_socket(
        quinn::EndpointConfig::default(),
        Some(server),
        socket,
        runtime,
    )
}

impl ConnHandle {
    /// Queues control-stream bytes.
    pub fn write(&self, bytes: Vec<u8>) {
        self.backlog.fetch_add(bytes.len(), Ordering::Relaxed);
        let _ = self.writer.send(WriterCmd::Bytes(bytes));
    }

    /// Control-stream bytes the peer has not taken yet (a client that stops reading its stream
    /// makes this grow until flow control lets more through).
    pub fn backlog(&self) -> usize {
        self.backlog.load(Ordering::Relaxed)
    }

    /// Sends a datagram now; false if the transport could not (too large, congested, gone).
    pub fn send_datagram(&self, bytes: Vec<u8>) -> bool {
        self.connection.send_datagram(bytes.into()).is_ok()
    }

    /// Finishes the stream after what was queued, then closes with the reason. The close
    /// happens after the linger even when the queued bytes never leave (a client that stops
    /// reading its stream blocks the writer; the connection must not outlive its session).
    pub fn close(&self, reason: DisconnectReason) {
        if self.writer.send(WriterCmd::Close(reason.clone())).is_err() {
            return close_now(&self.connection, &reason);
        }
        let (connection, linger) = (self.connection.clone(), self.linger);
        self.runtime.spawn(async move {
            tokio::time::sleep(linger + Duration::from_millis(100)).await;
            close_now(&connection, &reason);
        });
    }

    /// Largest datagram the path carries now.
    pub fn max_datagram_size(&self) -> Option<usize> {
        self.connection.max_datagram_size()
    }

    pub fn remote_address(&self) -> SocketAddr {
        self.connection.remote_address()
    }

    pub fn rtt(&self) -> Duration {
        self.connection.rtt()
    }
}

fn close_now(connection: &quinn::Connection, reason: &DisconnectReason) {
    connection.close(
        quinn::VarInt::from_u32(reason.code()),
        reason.to_string().as_bytes(),
    );
}

/// Transport settings both ends of a game connection use.
pub fn transport_config(idle_timeout: Duration, keep_alive: Duration) -> quinn::TransportConfig {
    let mut t = quinn::TransportConfig::default();
    t.max_idle_timeout(quinn::IdleTimeout::try_from(idle_timeout).ok());
    t.keep_alive_interval(Some(keep_alive));
    // One bidirectional control stream, opened by the client; nothing else.
    t.max_concurrent_bidi_streams(quinn::VarInt::from_u32(1));
    t.max_concurrent_uni_streams(quinn::VarInt::from_u32(0));
    t.stream_receive_window(quinn::VarInt::from_u32(256 * 1024));
    t.datagram_receive_buffer_size(Some(256 * 1024));
    t.datagram_send_buffer_size(1 << 20);
    t
}

/// Maps how a connection ended to a disconnect reason.
pub fn reason_of(e: &quinn::ConnectionError) -> DisconnectReason {
    match e {
        quinn::ConnectionError::ApplicationClosed(c) => DisconnectReason::from_close(
            c.error_code.into_inner(),
            &String::from_utf8_lossy(&c.reason),
        ),
        quinn::ConnectionError::TimedOut => DisconnectReason::IdleTimeout,
        quinn::ConnectionError::LocallyClosed => DisconnectReason::ServerShutdown,
        other => DisconnectReason::ProtocolViolation {
            detail: other.to_string(),
        },
    }
}

/// Settings of the accept loop.
#[derive(Debug, Clone, Copy)]
pub struct AcceptConfig {
    /// Connections (in handshake or game) beyond which new handshakes are refused outright.
    pub max_connections: usize,
    pub handshake_timeout: Duration,
    /// How long a closing connection waits for the peer to close after our goodbye.
    pub close_linger: Duration,
    pub limits: NetLimits,
}

/// Accepts connections until the endpoint closes.
pub async fn accept_loop(
    endpoint: quinn::Endpoint,
    events: std::sync::mpsc::Sender<NetEvent>,
    config: AcceptConfig,
    stats: Arc<EndpointStats>,
) {
    let next = Arc::new(AtomicU64::new(1));
    let origin = tokio::time::Instant::now();
    let gate = Arc::new(Mutex::new(HandshakeGate::new(
        config.limits,
        config.max_connections,
    )));
    while let Some(incoming) = endpoint.accept().await {
        let ip = incoming.remote_address().ip();
        let now = origin.elapsed();
        let mut g = gate.lock().unwrap_or_else(|p| p.into_inner());
        if !incoming.remote_address_validated() && g.wants_address_validation(now) {
            drop(g);
            stats.handshakes_retried.fetch_add(1, Ordering::Relaxed);
            if let Err(e) = incoming.retry() {
                e.into_incoming().ignore();
            }
            continue;
        }
        let verdict = g.admit(now, ip);
        drop(g);
        if let Err(rejection) = verdict {
            let counter = match rejection {
                HandshakeRejection::TooManyConnections => &stats.handshakes_refused,
                HandshakeRejection::TooManyFromIp => &stats.handshakes_refused_per_ip,
                HandshakeRejection::IpRate => &stats.handshakes_ignored_ip_rate,
                HandshakeRejection::GlobalRate | HandshakeRejection::TooManyAddresses => {
                    &stats.handshakes_ignored_rate
                }
            };
            counter.fetch_add(1, Ordering::Relaxed);
            if rejection.refuse() {
                incoming.refuse();
            } else {
                incoming.ignore();
            }
            continue;
        }
        stats.connections_open.fetch_add(1, Ordering::Relaxed);
        let (events, next, gate, stats) =
            (events.clone(), next.clone(), gate.clone(), stats.clone());
        tokio::spawn(async move {
            connection(incoming, events, next, config, &stats, origin).await;
            stats.connections_open.fetch_sub(1, Ordering::Relaxed);
            gate.lock()
                .unwrap_or_else(|p| p.into_inner())
                .release(origin.elapsed(), ip);
        });
    }
}

async fn connection(
    incoming: quinn::Incoming,
    events: std::sync::mpsc::Sender<NetEvent>,
    next: Arc<AtomicU64>,
    config: AcceptConfig,
    stats: &Arc<EndpointStats>,
    origin: tokio::time::Instant,
) {
    let fail = || {
        stats.handshakes_failed.fetch_add(1, Ordering::Relaxed);
    };
    let Ok(connecting) = incoming.accept() else {
        return fail();
    };
    let connection = match tokio::time::timeout(config.handshake_timeout, connecting).await {
        Ok(Ok(c)) => c,
        _ => return fail(),
    };
    let (send, mut recv) =
        match tokio::time::timeout(config.handshake_timeout, connection.accept_bi()).await {
            Ok(Ok(s)) => s,
            _ => {
                close_now(&connection, &DisconnectReason::HandshakeTimeout);
                return fail();
            }
        };
    let conn = next.fetch_add(1, Ordering::Relaxed);
    let (tx, rx) = mpsc::unbounded_channel();
    let backlog = Arc::new(AtomicUsize::new(0));
    let handle = ConnHandle {
        connection: connection.clone(),
        writer: tx,
        backlog: backlog.clone(),
        runtime: tokio::runtime::Handle::current(),
        linger: config.close_linger,
    };
    if events.send(NetEvent::Connected { conn, handle }).is_err() {
        return close_now(&connection, &DisconnectReason::ServerShutdown);
    }
    tokio::spawn(writer(
        send,
        rx,
        connection.clone(),
        config.close_linger,
        backlog,
    ));
    let limiter = Arc::new(Mutex::new(TrafficLimiter::new(&config.limits)));
    // Why the shell itself closed the connection (the datagram task reports it as the loss).
    let kicked: Arc<Mutex<Option<DisconnectReason>>> = Arc::default();
    {
        let (events, limiter, kicked) = (events.clone(), limiter.clone(), kicked.clone());
        let (connection, stats) = (connection.clone(), stats.clone());
        tokio::spawn(async move {
            let mut buf = vec![0u8; MAX_CLIENT_MESSAGE + 4];
            while let Ok(Some(n)) = recv.read(&mut buf).await {
                let verdict = limiter
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .stream(origin.elapsed(), n);
                if verdict == Verdict::Disconnect {
                    stats.rate_limit_disconnects.fetch_add(1, Ordering::Relaxed);
                    let reason = DisconnectReason::ProtocolViolation {
                        detail: "control stream over the byte rate limit".into(),
                    };
                    close_now(&connection, &reason);
                    *kicked.lock().unwrap_or_else(|p| p.into_inner()) = Some(reason);
                    break;
                }
                let bytes = buf[..n].to_vec();
                if events.send(NetEvent::Stream { conn, bytes }).is_err() {
                    break;
                }
            }
        });
    }
    let reason = loop {
        match connection.read_datagram().await {
            Ok(d) => {
                let verdict = limiter
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .datagram(origin.elapsed(), d.len());
                match verdict {
                    Verdict::Pass if d.len() > config.limits.max_datagram => {
                        stats.datagrams_oversized.fetch_add(1, Ordering::Relaxed);
                    }
                    Verdict::Pass => {
                        let bytes = d.to_vec();
                        if events.send(NetEvent::Datagram { conn, bytes }).is_err() {
                            break DisconnectReason::ServerShutdown;
                        }
                    }
                    Verdict::DropRate => {
                        stats.datagrams_rate_limited.fetch_add(1, Ordering::Relaxed);
                    }
                    Verdict::DropBytes => {
                        stats.datagrams_byte_limited.fetch_add(1, Ordering::Relaxed);
                    }
                    Verdict::Disconnect => {
                        stats.rate_limit_disconnects.fetch_add(1, Ordering::Relaxed);
                        let reason = DisconnectReason::ProtocolViolation {
                            detail: format!(
                                "client datagrams over the rate limit for {} s",
                                config.limits.rate_limit_kick_s
                            ),
                        };
                        close_now(&connection, &reason);
                        break reason;
                    }
                }
            }
            Err(e) => {
                if matches!(e, quinn::ConnectionError::TransportError(_)) {
                    stats.transport_errors.fetch_add(1, Ordering::Relaxed);
                }
                let shell = kicked.lock().unwrap_or_else(|p| p.into_inner()).take();
                break shell.unwrap_or_else(|| reason_of(&e));
            }
        }
    };
    let _ = events.send(NetEvent::Lost { conn, reason });
}

async fn writer(
    mut send: quinn::SendStream,
    mut rx: mpsc::UnboundedReceiver<WriterCmd>,
    connection: quinn::Connection,
    linger: Duration,
    backlog: Arc<AtomicUsize>,
) {
    while let Some(cmd) = rx.recv().await {
        match cmd {
            WriterCmd::Bytes(b) => {
                let ok = send.write_all(&b).await.is_ok();
                backlog.fetch_sub(b.len(), Ordering::Relaxed);
                if !ok {
                    break;
                }
            }
            WriterCmd::Close(reason) => {
                let _ = send.finish();
                // The peer closes on our goodbye; if it does not, close after the linger.
                let _ = tokio::time::timeout(linger, connection.closed()).await;
                close_now(&connection, &reason);
                break;
            }
        }
    }
}
