//! Tools for the hostile-peer tests: raw quinn clients that speak the wire format by hand
//! (hello, datagrams, arbitrary stream bytes) with our pinned certificate or with none, real
//! QUIC Initial packets captured from a quinn client (to replay, truncate or flood from many
//! ports), a UDP relay that can go silent, and readers of the server's per-connection stats.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use engine_protocol::EntityId;
use engine_protocol::messages::{
    ALPN, ClientCommand, ClientDatagram, ClientMsg, FrameReader, InputFrame, InputPacket,
    MAX_CLIENT_MESSAGE, MAX_SERVER_MESSAGE, PROTOCOL_VERSION, ServerMsg, Welcome, encode_frame,
};
use engine_server::net::host::{ClientInfo, HostConfig};
use engine_server::net::limits::NetLimits;
use engine_server::net::run::RunningServer;
use engine_server::net::session::SessionConfig;
use glam::Vec3;
use rustls::client::danger::{HandshakeSignatureValid, ServerCertVerified, ServerCertVerifier};
use rustls::pki_types::{CertificateDer, ServerName, UnixTime};

/// Host settings with short timeouts (tests take seconds) and the given limits.
pub fn host(limits: NetLimits) -> HostConfig {
    HostConfig {
        session: SessionConfig {
            handshake_timeout: Duration::from_secs(1),
            ..SessionConfig::default()
        },
        limits,
        ..HostConfig::default()
    }
}

/// Transport settings of a hostile client (quinn's defaults plus datagrams and keep-alive).
pub fn transport() -> quinn::TransportConfig {
    let mut t = quinn::TransportConfig::default();
    t.max_idle_timeout(quinn::IdleTimeout::try_from(Duration::from_secs(10)).ok());
    t.keep_alive_interval(Some(Duration::from_millis(500)));
    t
}

/// The client configuration pinned to the server's certificate (the real client's TLS code).
pub fn pinned(server: &RunningServer, t: quinn::TransportConfig) -> quinn::ClientConfig {
    engine_client::net::tls::client_config(server.fingerprint(), t).expect("client config")
}

/// Accepts any certificate: a client that does not care whom it talks to.
#[derive(Debug)]
struct AnyCert(Arc<rustls::crypto::CryptoProvider>);

impl ServerCertVerifier for AnyCert {
    fn verify_server_cert(
        &self,
        _: &CertificateDer<'_>,
        _: &[CertificateDer<'_>],
        _: &ServerName<'_>,
        _: &[u8],
        _: UnixTime,
    ) -> Result<ServerCertVerified, rustls::Error> {
        Ok(ServerCertVerified::assertion())
    }
    fn verify_tls12_signature(
        &self,
        m: &[u8],
        c: &CertificateDer<'_>,
        d: &rustls::DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls12_signature(m, c, d, &self.0.signature_verification_algorithms)
    }
    fn verify_tls13_signature(
        &self,
        m: &[u8],
        c: &CertificateDer<'_>,
        d: &rustls::DigitallySignedStruct,
    ) -> Result<HandshakeSignatureValid, rustls::Error> {
        rustls::crypto::verify_tls13_signature(m, c, d, &self.0.signature_verification_algorithms)
    }
    fn supported_verify_schemes(&self) -> Vec<rustls::SignatureScheme> {
        self.0.signature_verification_algorithms.supported_schemes()
    }
}

/// A client configuration offering `alpn` and accepting any certificate.
pub fn any_cert(alpn: &[u8], t: quinn::TransportConfig) -> quinn::ClientConfig {
    #[allow(deprecated, reason = "ring is the provider quinn is built with here")]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let mut tls = rustls::ClientConfig::builder_with_provider(provider.clone())
        .with_protocol_versions(&[&rustls::version::TLS13])
        .unwrap()
        .dangerous()
        .with_custom_certificate_verifier(Arc::new(AnyCert(provider)))
        .with_no_client_auth();
    tls.alpn_protocols = vec![alpn.to_vec()];
    let crypto = quinn::crypto::rustls::QuicClientConfig::try_from(tls).unwrap();
    let mut c = quinn::ClientConfig::new(Arc::new(crypto));
    c.transport_config(Arc::new(t));
    c
}

/// A client endpoint on `ip` (any 127.x.y.z works on Linux loopback) and an ephemeral port.
pub fn endpoint(ip: [u8; 4]) -> quinn::Endpoint {
    quinn::Endpoint::client(SocketAddr::from((ip, 0))).expect("client endpoint")
}

pub async fn connect(
    ep: &quinn::Endpoint,
    to: SocketAddr,
    config: quinn::ClientConfig,
) -> Result<quinn::Connection, quinn::ConnectionError> {
    ep.connect_with(config, to, "localhost")
        .expect("connect starts")
        .await
}

/// A hostile client with a control stream.
pub struct Peer {
    pub endpoint: quinn::Endpoint,
    pub conn: quinn::Connection,
    pub send: quinn::SendStream,
    pub recv: quinn::RecvStream,
    pub reader: FrameReader,
}

impl Peer {
    /// Connects (pinned) from `ip` and opens the control stream by writing `first` on it.
    pub async fn open(
        server: &RunningServer,
        ip: [u8; 4],
        t: quinn::TransportConfig,
        first: &[u8],
    ) -> Self {
        Self::open_via(server, server.addr(), ip, t, first).await
    }

    /// As `open`, but sending to `to` (a relay in front of the server).
    pub async fn open_via(
        server: &RunningServer,
        to: SocketAddr,
        ip: [u8; 4],
        t: quinn::TransportConfig,
        first: &[u8],
    ) -> Self {
        let endpoint = endpoint(ip);
        let conn = connect(&endpoint, to, pinned(server, t))
            .await
            .expect("handshake completes");
        let (mut send, recv) = conn.open_bi().await.expect("control stream");
        send.write_all(first).await.expect("first bytes");
        Self {
            endpoint,
            conn,
            send,
            recv,
            reader: FrameReader::new(MAX_SERVER_MESSAGE),
        }
    }

    /// Connects and joins as `name`: returns the peer and its `Welcome`.
    pub async fn join(server: &RunningServer, ip: [u8; 4], name: &str) -> (Self, Welcome) {
        Self::join_with(server, ip, name, transport()).await
    }

    pub async fn join_with(
        server: &RunningServer,
        ip: [u8; 4],
        name: &str,
        t: quinn::TransportConfig,
    ) -> (Self, Welcome) {
        let mut p = Self::open(server, ip, t, &hello(PROTOCOL_VERSION, name)).await;
        match p.next_msg(Duration::from_secs(30)).await {
            Some(ServerMsg::Welcome(w)) => (p, w),
            other => panic!("expected a Welcome, got {other:?}"),
        }
    }

    /// The next server message on the control stream (None: timeout or stream end).
    pub async fn next_msg(&mut self, timeout: Duration) -> Option<ServerMsg> {
        let deadline = tokio::time::Instant::now() + timeout;
        let mut buf = vec![0u8; 4096];
        loop {
            if let Ok(Some(m)) = self.reader.next_message::<ServerMsg>() {
                return Some(m);
            }
            let left = deadline.saturating_duration_since(tokio::time::Instant::now());
            match tokio::time::timeout(left, self.recv.read(&mut buf)).await {
                Ok(Ok(Some(n))) => self.reader.push(&buf[..n]),
                _ => return None,
            }
        }
    }

    pub fn datagram(&self, d: &ClientDatagram) {
        let _ = self.conn.send_datagram(d.encode().expect("encodes").into());
    }

    pub fn raw_datagram(&self, bytes: Vec<u8>) -> bool {
        self.conn.send_datagram(bytes.into()).is_ok()
    }

    /// Waits for the server to close the connection; its application close code and reason.
    pub async fn closed(&self, timeout: Duration) -> Option<(u64, String)> {
        match tokio::time::timeout(timeout, self.conn.closed()).await {
            Ok(quinn::ConnectionError::ApplicationClosed(c)) => Some((
                c.error_code.into_inner(),
                String::from_utf8_lossy(&c.reason).into_owned(),
            )),
            Ok(other) => Some((u64::MAX, other.to_string())),
            Err(_) => None,
        }
    }
}

pub fn hello(version: u32, name: &str) -> Vec<u8> {
    let mut b = Vec::new();
    let msg = ClientMsg::Hello {
        version,
        name: name.into(),
    };
    encode_frame(&msg, MAX_CLIENT_MESSAGE, &mut b).unwrap();
    b
}

/// An input datagram: `frames[0]` is `seq`, `frames[i]` is `seq - i`.
pub fn input(seq: u32, frames: Vec<Vec<ClientCommand>>) -> ClientDatagram {
    ClientDatagram::Input(InputPacket {
        seq,
        frames: frames
            .into_iter()
            .map(|commands| InputFrame {
                commands,
                ..Default::default()
            })
            .collect(),
    })
}

pub fn run() -> Vec<ClientCommand> {
    vec![ClientCommand::Move {
        forward: 1.0,
        strafe: 0.0,
        run: true,
    }]
}

/// The server's view of the connection whose player is called `name`.
pub fn info(server: &RunningServer, name: &str) -> Option<ClientInfo> {
    server.host().clients().into_iter().find(|c| c.name == name)
}

pub fn position(server: &RunningServer, entity: EntityId) -> Option<Vec3> {
    let h = server.host();
    let e = h.world().scene().get(entity)?;
    Some(e.physics.as_ref()?.position().as_vec3())
}

pub fn load(a: &std::sync::atomic::AtomicU64) -> u64 {
    a.load(Ordering::Relaxed)
}

/// Real QUIC Initial packets (one per fresh connection attempt, each with its own connection
/// id), captured by pointing a quinn client at a socket that never answers.
pub async fn initials(n: usize) -> Vec<Vec<u8>> {
    let sink = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let to = sink.local_addr().unwrap();
    let ep = endpoint([127, 0, 0, 1]);
    let mut attempts = Vec::new();
    let mut out = Vec::new();
    let mut buf = vec![0u8; 2048];
    let mut seen = std::collections::HashSet::new();
    for _ in 0..n {
        attempts.push(
            ep.connect_with(any_cert(ALPN, transport()), to, "localhost")
                .unwrap(),
        );
        loop {
            let (len, _) = tokio::time::timeout(Duration::from_secs(30), sink.recv_from(&mut buf))
                .await
                .expect("the client sends its Initial")
                .unwrap();
            // Long header, type Initial, padded to at least 1200 bytes, and not a retransmission
            // of an earlier attempt (same destination connection id).
            let dcid = buf.get(6..6 + usize::from(buf[5])).map(<[u8]>::to_vec);
            if len >= 1200 && buf[0] & 0xf0 == 0xc0 && dcid.is_some_and(|d| seen.insert(d)) {
                out.push(buf[..len].to_vec());
                break;
            }
        }
    }
    drop(attempts);
    ep.close(quinn::VarInt::from_u32(0), b"");
    out
}

/// A UDP relay between one client and the server that can be told to drop everything (a peer
/// that vanished without a word, or never reads anything).
pub struct Relay {
    pub addr: SocketAddr,
    pub silent: Arc<AtomicBool>,
    task: tokio::task::JoinHandle<()>,
}

impl Relay {
    pub async fn start(server: SocketAddr) -> Self {
        let front = Arc::new(tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap());
        let back = Arc::new(tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap());
        back.connect(server).await.unwrap();
        let addr = front.local_addr().unwrap();
        let silent = Arc::new(AtomicBool::new(false));
        let task = {
            let silent = silent.clone();
            tokio::spawn(async move {
                let mut client = None;
                let (mut a, mut b) = (vec![0u8; 65536], vec![0u8; 65536]);
                loop {
                    tokio::select! {
                        Ok((n, from)) = front.recv_from(&mut a) => {
                            client = Some(from);
                            if !silent.load(Ordering::Relaxed) {
                                let _ = back.send(&a[..n]).await;
                            }
                        }
                        Ok(n) = back.recv(&mut b) => {
                            if let (Some(c), false) = (client, silent.load(Ordering::Relaxed)) {
                                let _ = front.send_to(&b[..n], c).await;
                            }
                        }
                    }
                }
            })
        };
        Self { addr, silent, task }
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.task.abort();
    }
}
