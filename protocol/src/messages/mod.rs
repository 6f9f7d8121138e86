//! Control messages of the wire protocol: ALPN and version, the connection `Phase`, why a
//! connection ends (`DisconnectReason`) and the `verify(phase)` error, shared by both directions.
//! One file per direction: `client.rs` (client → server: `ClientMsg` on the control stream,
//! `ClientDatagram`), `server.rs` (server → client: `ServerMsg`, server datagrams told apart by
//! their first byte, `OwnState`); `framing.rs` (length-prefixed postcard framing, typed decode
//! errors, the size limits); `fingerprint.rs` (certificate pinning, the local rendezvous names).
//! Every item is re-exported here, so `messages::X` is the one path.
//!
//! No I/O and no game rules: this names what may be said, the server decides what it means.
//! `PROTOCOL.md` next to this crate is the prose specification. Decoding never panics on peer
//! bytes: every failure is a `DecodeError`.

use serde::{Deserialize, Serialize};
use thiserror::Error;

mod client;
mod fingerprint;
mod framing;
mod server;

pub use client::*;
pub use fingerprint::*;
pub use framing::*;
pub use server::*;

/// TLS ALPN identifier. It never changes between versions, so a version mismatch is reported
/// in-band with a clear reason instead of as an opaque TLS alert.
pub const ALPN: &[u8] = b"deferred-engine";
/// Version of everything in this crate that goes on the wire (messages and snapshot codec).
/// 7: spectators (`ClientMsg::Spectate`, `ClientDatagram::Camera`,
/// `DisconnectReason::SpectatorsFull`, a spectator's `Welcome` names `EntityId::NOBODY`).
pub const PROTOCOL_VERSION: u32 = 7;
/// Default UDP port of the dedicated server.
pub const DEFAULT_PORT: u16 = 4433;

/// Where a connection is in its life; decides which messages are legal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Phase {
    /// Transport up, `Hello` / `Welcome` not yet exchanged.
    Handshake,
    /// Joined: inputs, acks, snapshots and world messages flow.
    InGame,
    /// One side said goodbye; only `Bye` is still legal.
    Closing,
}

/// Why a connection ended or was refused. Sent in `Bye` / `Refused` and as the QUIC application
/// close code (`code()`) with `to_string()` as the close reason, so even a peer that cannot
/// decode our messages can show it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum DisconnectReason {
    /// The player quit.
    ClientQuit,
    /// The server is shutting down (restart: reconnecting later may work).
    ServerShutdown,
    /// Every player slot is taken.
    ServerFull { max_clients: u32 },
    /// The two sides speak different protocol versions.
    VersionMismatch { server: u32, client: u32 },
    /// Nothing was heard for the idle timeout.
    IdleTimeout,
    /// The handshake was not completed in time.
    HandshakeTimeout,
    /// The peer sent something malformed or illegal in its phase.
    ProtocolViolation { detail: String },
    /// An operator removed the client.
    Kicked { detail: String },
    /// The server switched to another map: reconnect to play on it (clients do so on their own).
    MapChange { map: String },
    /// Every spectator slot is taken. Added in version 7.
    SpectatorsFull { max_spectators: u32 },
}

impl DisconnectReason {
    /// QUIC application error code for this reason (0 is a normal close).
    pub fn code(&self) -> u32 {
        match self {
            DisconnectReason::ClientQuit => 0,
            DisconnectReason::ServerShutdown => 1,
            DisconnectReason::ServerFull { .. } => 2,
            DisconnectReason::VersionMismatch { .. } => 3,
            DisconnectReason::IdleTimeout => 4,
            DisconnectReason::HandshakeTimeout => 5,
            DisconnectReason::ProtocolViolation { .. } => 6,
            DisconnectReason::Kicked { .. } => 7,
            DisconnectReason::MapChange { .. } => 8,
            DisconnectReason::SpectatorsFull { .. } => 9,
        }
    }

    /// Should a client try again later on its own?
    pub fn retryable(&self) -> bool {
        matches!(
            self,
            DisconnectReason::ServerShutdown
                | DisconnectReason::ServerFull { .. }
                | DisconnectReason::IdleTimeout
                | DisconnectReason::HandshakeTimeout
                | DisconnectReason::MapChange { .. }
                | DisconnectReason::SpectatorsFull { .. }
        )
    }

    /// Best-effort reconstruction from a QUIC close (code + reason text) when no `Bye` arrived.
    pub fn from_close(code: u64, reason: &str) -> Self {
        match code {
            0 => DisconnectReason::ClientQuit,
            1 => DisconnectReason::ServerShutdown,
            2 => DisconnectReason::ServerFull { max_clients: 0 },
            3 => DisconnectReason::VersionMismatch {
                server: 0,
                client: PROTOCOL_VERSION,
            },
            4 => DisconnectReason::IdleTimeout,
            5 => DisconnectReason::HandshakeTimeout,
            7 => DisconnectReason::Kicked {
                detail: reason.to_string(),
            },
            8 => DisconnectReason::MapChange {
                map: reason.to_string(),
            },
            9 => DisconnectReason::SpectatorsFull { max_spectators: 0 },
            _ => DisconnectReason::ProtocolViolation {
                detail: reason.to_string(),
            },
        }
    }
}

impl std::fmt::Display for DisconnectReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DisconnectReason::ClientQuit => write!(f, "client quit"),
            DisconnectReason::ServerShutdown => write!(f, "server shutting down"),
            DisconnectReason::ServerFull { max_clients } => {
                write!(f, "server full ({max_clients} players); try again later")
            }
            DisconnectReason::VersionMismatch { server, client } => write!(
                f,
                "protocol version mismatch: server speaks version {server}, client version \
                 {client}; use a client and server built from the same release"
            ),
            DisconnectReason::IdleTimeout => write!(f, "nothing heard from the peer: timed out"),
            DisconnectReason::HandshakeTimeout => write!(f, "handshake not completed in time"),
            DisconnectReason::ProtocolViolation { detail } => {
                write!(f, "protocol violation: {detail}")
            }
            DisconnectReason::Kicked { detail } => write!(f, "kicked: {detail}"),
            DisconnectReason::MapChange { map } => {
                write!(f, "server changed map to {map}; reconnect to play on it")
            }
            DisconnectReason::SpectatorsFull { max_spectators } => {
                write!(
                    f,
                    "no spectator slot free ({max_spectators} spectators); try again later"
                )
            }
        }
    }
}

/// A message in the wrong phase or with out-of-range contents.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum VerifyError {
    #[error("{message} is not allowed in phase {phase:?}")]
    WrongPhase { message: &'static str, phase: Phase },
    #[error("{what} is {len}, the limit is {max}")]
    TooLong {
        what: &'static str,
        len: usize,
        max: usize,
    },
    #[error("{0}")]
    Invalid(&'static str),
}

fn check_name(name: &str, what: &'static str, max: usize) -> Result<(), VerifyError> {
    if name.len() > max {
        return Err(VerifyError::TooLong {
            what,
            len: name.len(),
            max,
        });
    }
    if name.chars().any(char::is_control) {
        return Err(VerifyError::Invalid("name contains control characters"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn datagrams_roundtrip_and_reject_trailing_bytes() {
        let d = ClientDatagram::Input(InputPacket {
            seq: 77,
            frames: vec![
                InputFrame {
                    commands: vec![
                        ClientCommand::Move {
                            forward: 1.0,
                            strafe: -0.5,
                            run: true,
                        },
                        ClientCommand::Jump,
                    ],
                    ..Default::default()
                };
                INPUT_REDUNDANCY
            ],
        });
        let bytes = d.encode().unwrap();
        assert_eq!(ClientDatagram::decode(&bytes).unwrap(), d);
        let mut longer = bytes.clone();
        longer.push(0);
        assert_eq!(
            ClientDatagram::decode(&longer),
            Err(DecodeError::Trailing(1))
        );
        assert_eq!(ClientDatagram::decode(&[]), Err(DecodeError::Empty));
        let pong = Pong {
            nonce: 1,
            client_time_us: 2,
            server_tick: 3,
            since_tick_us: 4,
        };
        let encoded = pong.encode();
        assert_eq!(
            ServerDatagram::decode(&encoded),
            Ok(ServerDatagram::Pong(pong))
        );
        assert_eq!(
            ServerDatagram::decode(&[9, 1]),
            Err(DecodeError::UnknownDatagramKind(9))
        );
        let snap = [crate::snapshot::SNAPSHOT_TAG, 1, 2];
        assert_eq!(
            ServerDatagram::decode(&snap),
            Ok(ServerDatagram::Snapshot(&snap[..]))
        );
    }

    #[test]
    fn every_byte_string_decodes_without_panicking() {
        let mut x = 0x1234_5678u32;
        for len in 0..64 {
            for _ in 0..200 {
                let bytes: Vec<u8> = (0..len)
                    .map(|_| {
                        x ^= x << 13;
                        x ^= x >> 17;
                        x ^= x << 5;
                        x as u8
                    })
                    .collect();
                let _ = ClientDatagram::decode(&bytes);
                let mut r = FrameReader::new(MAX_SERVER_MESSAGE);
                r.push(&bytes);
                while let Ok(Some(_)) = r.next_message::<ServerMsg>() {}
            }
        }
    }
}
