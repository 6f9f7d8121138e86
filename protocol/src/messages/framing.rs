//! Length-prefixed postcard framing of the control stream (`encode_frame`, `FrameReader`,
//! `peek_hello_version`), exact decoding, the typed encode and decode errors and the size
//! limits of every message.

use serde::Serialize;
use thiserror::Error;

/// Longest `ServerMsg::Notice` text, bytes.
pub const MAX_NOTICE_LEN: usize = 512;
/// Largest framed message a client may send on the control stream (payload bytes).
pub const MAX_CLIENT_MESSAGE: usize = 1024;
/// Largest framed message the server sends on the control stream (payload bytes).
pub const MAX_SERVER_MESSAGE: usize = 16 * 1024;
/// Largest datagram a client may send.
pub const MAX_CLIENT_DATAGRAM: usize = 512;
/// Most input frames one input datagram carries (the newest plus the ones before it).
pub const MAX_INPUT_FRAMES: usize = 8;
/// Input frames a client repeats by default (one lost datagram loses nothing, three in a row
/// lose nothing either).
pub const INPUT_REDUNDANCY: usize = 4;
/// Most commands in one input frame.
pub const MAX_COMMANDS_PER_FRAME: usize = 8;
/// Longest player name (bytes of UTF-8).
pub const MAX_NAME_LEN: usize = 32;
/// Longest entity name the server sends in a spawn (bytes of UTF-8).
pub const MAX_ENTITY_NAME_LEN: usize = 64;
/// Most scoreboard rows in one match-state message.
pub const MAX_SCORE_ROWS: usize = 256;
/// Bytes of the length prefix in front of every stream message.
pub const FRAME_PREFIX: usize = 4;

/// A decode failure; never a panic.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum DecodeError {
    #[error("message of {len} bytes exceeds the limit of {max}")]
    TooLarge { len: usize, max: usize },
    #[error("empty message")]
    Empty,
    #[error("malformed message: {0}")]
    Malformed(String),
    #[error("{0} unread bytes after the message")]
    Trailing(usize),
    #[error("unknown server datagram kind {0}")]
    UnknownDatagramKind(u8),
}

impl From<postcard::Error> for DecodeError {
    fn from(e: postcard::Error) -> Self {
        DecodeError::Malformed(e.to_string())
    }
}

/// An encode failure (a message over its limit: a bug on the sending side, reported, not sent).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum EncodeError {
    #[error("message of {len} bytes exceeds the limit of {max}")]
    TooLarge { len: usize, max: usize },
    #[error("cannot encode: {0}")]
    Serialize(String),
}

impl From<postcard::Error> for EncodeError {
    fn from(e: postcard::Error) -> Self {
        EncodeError::Serialize(e.to_string())
    }
}

pub(super) fn decode_exact<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, DecodeError> {
    if bytes.is_empty() {
        return Err(DecodeError::Empty);
    }
    let (value, rest) = postcard::take_from_bytes(bytes)?;
    if !rest.is_empty() {
        return Err(DecodeError::Trailing(rest.len()));
    }
    Ok(value)
}

/// Appends `msg` to `out` as one stream frame: a 4-byte little-endian payload length, then the
/// postcard payload. Fails (writing nothing) if the payload exceeds `max`.
pub fn encode_frame<T: Serialize>(
    msg: &T,
    max: usize,
    out: &mut Vec<u8>,
) -> Result<(), EncodeError> {
    let body = postcard::to_allocvec(msg)?;
    if body.len() > max {
        return Err(EncodeError::TooLarge {
            len: body.len(),
            max,
        });
    }
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&body);
    Ok(())
}

/// The protocol version a client's first stream frame claims, read without decoding the rest
/// (so a newer client's `Hello` can still be refused with a clear reason). `None` if the bytes
/// do not start with a complete `Hello` prefix yet or are not a `Hello` at all.
pub fn peek_hello_version(stream: &[u8]) -> Option<u32> {
    let body = stream.get(FRAME_PREFIX..)?;
    let (&variant, rest) = body.split_first()?;
    // `Hello` (0) and `Spectate` (2) both lead with the version.
    if variant != 0 && variant != 2 {
        return None;
    }
    let mut v: u64 = 0;
    for (i, &b) in rest.iter().take(5).enumerate() {
        v |= u64::from(b & 0x7f) << (7 * i);
        if b & 0x80 == 0 {
            return u32::try_from(v).ok();
        }
    }
    None
}

/// Reassembles stream frames from arbitrary chunks. Holds at most one frame (`max` + prefix)
/// of unread bytes; a declared length over `max` is an error before any of it is buffered.
#[derive(Debug, Clone)]
pub struct FrameReader {
    buf: Vec<u8>,
    start: usize,
    max: usize,
}

impl FrameReader {
    pub fn new(max: usize) -> Self {
        Self {
            buf: Vec::new(),
            start: 0,
            max,
        }
    }

    /// Appends received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.start > 0 && self.start == self.buf.len() {
            self.buf.clear();
            self.start = 0;
        }
        self.buf.extend_from_slice(bytes);
    }

    /// Unread bytes (for peeking at the first frame before decoding it).
    pub fn pending(&self) -> &[u8] {
        &self.buf[self.start..]
    }

    /// The next complete message, `Ok(None)` if more bytes are needed. After an error the
    /// stream is unusable (framing is lost): close the connection.
    pub fn next_message<T: serde::de::DeserializeOwned>(
        &mut self,
    ) -> Result<Option<T>, DecodeError> {
        let pending = &self.buf[self.start..];
        let Some(prefix) = pending.get(..FRAME_PREFIX) else {
            return Ok(None);
        };
        let len = u32::from_le_bytes([prefix[0], prefix[1], prefix[2], prefix[3]]) as usize;
        if len > self.max {
            return Err(DecodeError::TooLarge { len, max: self.max });
        }
        let Some(body) = pending.get(FRAME_PREFIX..FRAME_PREFIX + len) else {
            return Ok(None);
        };
        let msg = decode_exact(body);
        self.start += FRAME_PREFIX + len;
        if self.start > 4096 && self.start * 2 > self.buf.len() {
            self.buf.drain(..self.start);
            self.start = 0;
        }
        msg.map(Some)
    }
}

#[cfg(test)]
mod tests {
    use crate::messages::*;

    #[test]
    fn frames_roundtrip_across_arbitrary_chunks() {
        let msgs = vec![
            ClientMsg::Hello {
                version: PROTOCOL_VERSION,
                name: "ann".into(),
            },
            ClientMsg::Bye {
                reason: DisconnectReason::ClientQuit,
            },
        ];
        let mut bytes = Vec::new();
        for m in &msgs {
            encode_frame(m, MAX_CLIENT_MESSAGE, &mut bytes).unwrap();
        }
        for chunk in 1..bytes.len() {
            let mut r = FrameReader::new(MAX_CLIENT_MESSAGE);
            let mut got = Vec::new();
            for c in bytes.chunks(chunk) {
                r.push(c);
                while let Some(m) = r.next_message::<ClientMsg>().unwrap() {
                    got.push(m);
                }
            }
            assert_eq!(got, msgs, "chunk size {chunk}");
        }
    }

    #[test]
    fn oversized_and_garbage_frames_are_errors() {
        let mut r = FrameReader::new(16);
        r.push(&1000u32.to_le_bytes());
        assert_eq!(
            r.next_message::<ClientMsg>(),
            Err(DecodeError::TooLarge { len: 1000, max: 16 })
        );
        let mut r = FrameReader::new(16);
        r.push(&3u32.to_le_bytes());
        r.push(&[0xff, 0xff, 0xff]);
        assert!(matches!(
            r.next_message::<ClientMsg>(),
            Err(DecodeError::Malformed(_))
        ));
        let mut big = Vec::new();
        let long = ClientMsg::Hello {
            version: 1,
            name: "x".repeat(100),
        };
        assert!(encode_frame(&long, 16, &mut big).is_err());
        assert!(big.is_empty());
    }

    #[test]
    fn hello_version_is_readable_without_decoding_the_rest() {
        let mut bytes = Vec::new();
        let hello = ClientMsg::Hello {
            version: 300,
            name: "bob".into(),
        };
        encode_frame(&hello, MAX_CLIENT_MESSAGE, &mut bytes).unwrap();
        assert_eq!(peek_hello_version(&bytes), Some(300));
        assert_eq!(peek_hello_version(&bytes[..5]), None);
        let mut bye = Vec::new();
        let msg = ClientMsg::Bye {
            reason: DisconnectReason::ClientQuit,
        };
        encode_frame(&msg, MAX_CLIENT_MESSAGE, &mut bye).unwrap();
        assert_eq!(peek_hello_version(&bye), None);
    }
}
