//! Client → server messages: the commands of one input frame, the input datagram, the control
//! stream's `ClientMsg` and the `ClientDatagram`, each with its `verify(phase)`.

use serde::{Deserialize, Serialize};

use super::framing::decode_exact;
use super::{
    DecodeError, DisconnectReason, EncodeError, MAX_CLIENT_DATAGRAM, MAX_COMMANDS_PER_FRAME,
    MAX_INPUT_FRAMES, MAX_NAME_LEN, Phase, VerifyError, check_name,
};

/// A command a client may send for the entity it controls. Mirrors the server's logic
/// `Command` without the server-internal variants (damage, elevator calls): those cannot even be
/// expressed by a client.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum ClientCommand {
    /// Movement intent in [−1, 1] along the heading and to the right; `run` picks run speed.
    Move {
        forward: f32,
        strafe: f32,
        run: bool,
    },
    /// Absolute look angles, radians.
    Look {
        yaw: f32,
        pitch: f32,
    },
    Jump,
    Fire,
    Use,
    Respawn,
}

/// The commands of one client tick. The server applies one frame per tick, in sequence order
/// (version 4), so a client predicting one tick per frame steps exactly as the server does.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InputFrame {
    pub commands: Vec<ClientCommand>,
    /// The tick the client was showing (its interpolated render time) when it sampled this
    /// frame: whole ticks, then 1/256ths. The server resolves this frame's hitscan shots against
    /// the world as it was then (lag compensation, capped). Added in version 4.
    pub render_tick: u32,
    pub render_frac: u8,
}

impl InputFrame {
    /// A frame of `commands` sampled while showing tick `render_tick + render_frac / 256`.
    pub fn new(commands: Vec<ClientCommand>, render_time_ticks: f64) -> Self {
        let t = if render_time_ticks.is_finite() {
            render_time_ticks.clamp(0.0, u32::MAX as f64)
        } else {
            0.0
        };
        let whole = t.floor();
        Self {
            commands,
            render_tick: whole as u32,
            render_frac: ((t - whole) * 256.0).floor().clamp(0.0, 255.0) as u8,
        }
    }

    /// The render time in ticks.
    pub fn render_time(&self) -> f64 {
        self.render_tick as f64 + self.render_frac as f64 / 256.0
    }
}

/// One input datagram: frames `seq, seq-1, ...` (newest first). The server applies each sequence
/// number at most once, so repeats cost bandwidth, never double moves.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InputPacket {
    /// Sequence number of `frames[0]`; frame `i` has sequence `seq - i`.
    pub seq: u32,
    pub frames: Vec<InputFrame>,
}

/// Messages a client sends on its control stream.
///
/// Compatibility: `Hello` is variant 0 and its first field is the version, in every version of
/// the protocol (see `peek_hello_version`); `Spectate` (variant 2, added in version 7) starts
/// the same way.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ClientMsg {
    Hello {
        version: u32,
        name: String,
    },
    Bye {
        reason: DisconnectReason,
    },
    /// Join as a spectator: no body, no commands; the view follows the camera the client
    /// reports (`ClientDatagram::Camera`). Added in version 7.
    Spectate {
        version: u32,
        name: String,
    },
}

impl ClientMsg {
    pub fn verify(&self, phase: Phase) -> Result<(), VerifyError> {
        match self {
            ClientMsg::Hello { name, .. } | ClientMsg::Spectate { name, .. } => {
                if phase != Phase::Handshake {
                    return Err(VerifyError::WrongPhase {
                        message: "Hello",
                        phase,
                    });
                }
                check_name(name, "player name", MAX_NAME_LEN)
            }
            ClientMsg::Bye { .. } => Ok(()),
        }
    }
}

/// Messages a client sends as datagrams.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ClientDatagram {
    Input(InputPacket),
    /// The client has the complete snapshot of `tick`: the server may delta against it.
    Ack {
        tick: u32,
    },
    /// Clock sync and round-trip measurement; answered by a `Pong` datagram.
    Ping {
        nonce: u32,
        client_time_us: u64,
    },
    /// A spectator's camera position: the centre of its area of interest. Added in version 7.
    Camera {
        position: [f32; 3],
    },
}

impl ClientDatagram {
    pub fn verify(&self, phase: Phase) -> Result<(), VerifyError> {
        if phase != Phase::InGame {
            return Err(VerifyError::WrongPhase {
                message: "datagram",
                phase,
            });
        }
        if let ClientDatagram::Camera { position } = self
            && !position.iter().all(|v| v.is_finite())
        {
            return Err(VerifyError::Invalid("camera position is not finite"));
        }
        if let ClientDatagram::Input(p) = self {
            if p.frames.is_empty() {
                return Err(VerifyError::Invalid("input datagram without frames"));
            }
            if p.frames.len() > MAX_INPUT_FRAMES {
                return Err(VerifyError::TooLong {
                    what: "input frames",
                    len: p.frames.len(),
                    max: MAX_INPUT_FRAMES,
                });
            }
            if let Some(f) = p
                .frames
                .iter()
                .find(|f| f.commands.len() > MAX_COMMANDS_PER_FRAME)
            {
                return Err(VerifyError::TooLong {
                    what: "commands in one frame",
                    len: f.commands.len(),
                    max: MAX_COMMANDS_PER_FRAME,
                });
            }
        }
        Ok(())
    }

    /// Encodes a datagram (no length prefix: a datagram is one message).
    pub fn encode(&self) -> Result<Vec<u8>, EncodeError> {
        let bytes = postcard::to_allocvec(self)?;
        if bytes.len() > MAX_CLIENT_DATAGRAM {
            return Err(EncodeError::TooLarge {
                len: bytes.len(),
                max: MAX_CLIENT_DATAGRAM,
            });
        }
        Ok(bytes)
    }

    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        if bytes.len() > MAX_CLIENT_DATAGRAM {
            return Err(DecodeError::TooLarge {
                len: bytes.len(),
                max: MAX_CLIENT_DATAGRAM,
            });
        }
        decode_exact(bytes)
    }
}

#[cfg(test)]
mod tests {
    use crate::messages::*;

    #[test]
    fn verify_checks_phase_and_limits() {
        let hello = ClientMsg::Hello {
            version: 1,
            name: "ok".into(),
        };
        assert!(hello.verify(Phase::Handshake).is_ok());
        assert!(hello.verify(Phase::InGame).is_err());
        let bad = ClientMsg::Hello {
            version: 1,
            name: "a\u{7}".into(),
        };
        assert!(bad.verify(Phase::Handshake).is_err());
        let input = ClientDatagram::Input(InputPacket {
            seq: 9,
            frames: vec![InputFrame::default(); MAX_INPUT_FRAMES + 1],
        });
        assert!(input.verify(Phase::InGame).is_err());
        let ack = ClientDatagram::Ack { tick: 3 };
        assert!(ack.verify(Phase::Handshake).is_err());
        assert!(ack.verify(Phase::InGame).is_ok());
    }
}
