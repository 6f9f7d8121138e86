//! The tokio + quinn shell: binds the UDP endpoint, accepts connections (refusing handshakes
//! beyond a hard cap before any work is done), waits for the client's control stream, then runs
//! one reader task (stream bytes), one datagram task and one writer task per connection. It
//! only moves bytes: everything it receives goes to the tick thread as a `NetEvent`, everything
//! the host wants sent arrives through a `ConnHandle`.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::Duration;

use engine_protocol::messages::{DisconnectReason, MAX_CLIENT_MESSAGE};
use tokio::sync::mpsc;

use super::host::ConnId;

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
}

/// Counters of the shell.
#[derive(Debug, Default)]
pub struct EndpointStats {
    pub handshakes_refused: AtomicU64,
    pub handshakes_failed: AtomicU64,
    pub datagrams_unsent: AtomicU64,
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

    /// Finishes the stream after what was queued, then closes with the reason.
    pub fn close(&self, reason: DisconnectReason) {
        if self.writer.send(WriterCmd::Close(reason.clone())).is_err() {
            close_now(&self.connection, &reason);
        }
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
}

/// Accepts connections until the endpoint closes.
pub async fn accept_loop(
    endpoint: quinn::Endpoint,
    events: std::sync::mpsc::Sender<NetEvent>,
    config: AcceptConfig,
    stats: Arc<EndpointStats>,
) {
    let next = Arc::new(AtomicU64::new(1));
    let open = Arc::new(AtomicUsize::new(0));
    while let Some(incoming) = endpoint.accept().await {
        if open.load(Ordering::Relaxed) >= config.max_connections {
            stats.handshakes_refused.fetch_add(1, Ordering::Relaxed);
            incoming.refuse();
            continue;
        }
        open.fetch_add(1, Ordering::Relaxed);
        let (events, next, open, stats) =
            (events.clone(), next.clone(), open.clone(), stats.clone());
        tokio::spawn(async move {
            connection(incoming, events, next, config, &stats).await;
            open.fetch_sub(1, Ordering::Relaxed);
        });
    }
}

async fn connection(
    incoming: quinn::Incoming,
    events: std::sync::mpsc::Sender<NetEvent>,
    next: Arc<AtomicU64>,
    config: AcceptConfig,
    stats: &EndpointStats,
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
    let stream_events = events.clone();
    tokio::spawn(async move {
        let mut buf = vec![0u8; MAX_CLIENT_MESSAGE + 4];
        while let Ok(Some(n)) = recv.read(&mut buf).await {
            let bytes = buf[..n].to_vec();
            if stream_events
                .send(NetEvent::Stream { conn, bytes })
                .is_err()
            {
                break;
            }
        }
    });
    let reason = loop {
        match connection.read_datagram().await {
            Ok(d) => {
                let bytes = d.to_vec();
                if events.send(NetEvent::Datagram { conn, bytes }).is_err() {
                    break DisconnectReason::ServerShutdown;
                }
            }
            Err(e) => break reason_of(&e),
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
