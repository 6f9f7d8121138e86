//! The demo file: what an all-seeing client heard, tick by tick, so that a recording plays back
//! through the same session, interpolation and renderer as a live game. No I/O: records are
//! encoded to bytes and parsed from bytes; the server's writer thread and the client's loader
//! do the file work. The layout is specified in `PROTOCOL.md` ("Demo files").
//!
//! A file is a header and then one record per snapshot tick:
//!
//! ```text
//! header:  "ENGDEMO\0"  u32 format  u32 len  u32 crc32  postcard(DemoHeader)
//! record:  u32 len  u32 crc32  postcard(DemoRecord)
//! ```
//!
//! Integers are little-endian; `crc32` is the IEEE CRC of the `len` bytes that follow. A record
//! carries the control-stream frames and the datagrams of its tick exactly as a connection
//! would carry them. A keyframe record's snapshot is encoded against no baseline and it also
//! carries a catalog (a spawn for every entity alive, the match state), so playback can start
//! at any keyframe. A torn or corrupt tail ends the demo at the last good record and is
//! reported with its byte offset.

use serde::{Deserialize, Serialize};

use crate::EntityId;
use crate::messages::Welcome;

/// The first eight bytes of every demo file.
pub const DEMO_MAGIC: [u8; 8] = *b"ENGDEMO\0";
/// The layout version this crate writes and reads.
pub const DEMO_FORMAT_VERSION: u32 = 1;
/// Bytes before the header's payload (magic, format, length, checksum).
pub const HEADER_PREFIX: usize = 20;
/// Bytes before a record's payload (length, checksum).
pub const RECORD_PREFIX: usize = 8;
/// Largest header or record accepted: a corrupt length cannot make a reader allocate more.
pub const MAX_RECORD_BYTES: usize = 16 << 20;
/// The entity id the header's `Welcome` names as the viewer's player: no entity.
pub const NOBODY: EntityId = EntityId::NOBODY;

/// What the recording is of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DemoHeader {
    /// The welcome an all-seeing client would get (its `player` is [`NOBODY`]): protocol
    /// version, rates, map name and SHA-256, the codec's bounds, the movement constants.
    pub welcome: Welcome,
    /// The first recorded tick.
    pub start_tick: u32,
    /// Ticks between keyframes (seek points).
    pub keyframe_every: u32,
    /// A body the demo is about (a soak violation's): players highlight and follow it.
    pub marked: Option<EntityId>,
    /// Free text: what was recorded and why (server version, soak seed, the violation).
    pub note: String,
}

/// One snapshot tick of a recording.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DemoRecord {
    pub tick: u32,
    /// The snapshot is self-contained and `catalog` is filled: playback may start here.
    pub keyframe: bool,
    /// Length-prefixed `ServerMsg` frames re-establishing what a viewer starting here must
    /// know (a spawn per known entity, then the match state); only in keyframes, and skipped
    /// by a player already playing.
    pub catalog: Vec<u8>,
    /// Length-prefixed `ServerMsg` frames of this tick, as the control stream carries them.
    pub stream: Vec<u8>,
    /// The tick's datagrams (the snapshot's parts), as a connection carries them.
    pub datagrams: Vec<Vec<u8>>,
}

/// Why a demo (or the rest of it) cannot be read. `offset` is the byte of the file where the
/// bad part starts.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DemoError {
    #[error("not a demo file (no ENGDEMO signature)")]
    NotADemo,
    #[error("demo format {found}, this build reads format {DEMO_FORMAT_VERSION}")]
    Format { found: u32 },
    #[error("byte {offset}: the file ends inside a {what} ({missing} bytes missing)")]
    Truncated {
        offset: u64,
        what: &'static str,
        missing: u64,
    },
    #[error("byte {offset}: {what} of {len} bytes is over the {MAX_RECORD_BYTES}-byte limit")]
    TooLarge {
        offset: u64,
        what: &'static str,
        len: u64,
    },
    #[error("byte {offset}: {what} checksum mismatch (corrupt)")]
    Checksum { offset: u64, what: &'static str },
    #[error("byte {offset}: {what} does not decode: {detail}")]
    Malformed {
        offset: u64,
        what: &'static str,
        detail: String,
    },
    #[error("byte {offset}: record of tick {tick} follows tick {previous}")]
    OutOfOrder {
        offset: u64,
        tick: u32,
        previous: u32,
    },
}

impl DemoError {
    /// The byte offset of the bad part, when there is one.
    pub fn offset(&self) -> Option<u64> {
        match *self {
            DemoError::NotADemo | DemoError::Format { .. } => Some(0),
            DemoError::Truncated { offset, .. }
            | DemoError::TooLarge { offset, .. }
            | DemoError::Checksum { offset, .. }
            | DemoError::Malformed { offset, .. }
            | DemoError::OutOfOrder { offset, .. } => Some(offset),
        }
    }
}

/// The IEEE CRC-32 (the zlib / PNG one).
pub fn crc32(bytes: &[u8]) -> u32 {
    const fn table() -> [u32; 256] {
        let mut t = [0u32; 256];
        let mut i = 0;
        while i < 256 {
            let mut c = i as u32;
            let mut k = 0;
            while k < 8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
                k += 1;
            }
            t[i] = c;
            i += 1;
        }
        t
    }
    static TABLE: [u32; 256] = table();
    let mut c = !0u32;
    for &b in bytes {
        c = TABLE[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8);
    }
    !c
}

fn push_framed(out: &mut Vec<u8>, payload: &[u8]) {
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    out.extend_from_slice(&crc32(payload).to_le_bytes());
    out.extend_from_slice(payload);
}

/// The header's bytes (the start of the file).
pub fn encode_header(header: &DemoHeader) -> Result<Vec<u8>, postcard::Error> {
    let payload = postcard::to_allocvec(header)?;
    let mut out = Vec::with_capacity(HEADER_PREFIX + payload.len());
    out.extend_from_slice(&DEMO_MAGIC);
    out.extend_from_slice(&DEMO_FORMAT_VERSION.to_le_bytes());
    push_framed(&mut out, &payload);
    Ok(out)
}

/// One record's bytes, appended to `out`.
pub fn encode_record(record: &DemoRecord, out: &mut Vec<u8>) -> Result<(), postcard::Error> {
    let payload = postcard::to_allocvec(record)?;
    push_framed(out, &payload);
    Ok(())
}

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    let mut b = [0u8; 4];
    b.copy_from_slice(&bytes[at..at + 4]);
    u32::from_le_bytes(b)
}

/// Reads one length- and checksum-framed payload at `at`; its end on success.
fn framed<'a>(
    bytes: &'a [u8],
    at: usize,
    what: &'static str,
) -> Result<(&'a [u8], usize), DemoError> {
    let offset = at as u64;
    let left = bytes.len().saturating_sub(at);
    if left < RECORD_PREFIX {
        return Err(DemoError::Truncated {
            offset,
            what,
            missing: (RECORD_PREFIX - left) as u64,
        });
    }
    let len = u32_at(bytes, at) as usize;
    if len > MAX_RECORD_BYTES {
        return Err(DemoError::TooLarge {
            offset,
            what,
            len: len as u64,
        });
    }
    let start = at + RECORD_PREFIX;
    let end = start + len;
    if end > bytes.len() {
        return Err(DemoError::Truncated {
            offset,
            what,
            missing: (end - bytes.len()) as u64,
        });
    }
    let payload = &bytes[start..end];
    if crc32(payload) != u32_at(bytes, at + 4) {
        return Err(DemoError::Checksum { offset, what });
    }
    Ok((payload, end))
}

/// A parsed demo: its header, its good records in tick order, and what stopped the reading
/// early (a torn or corrupt tail), if anything did.
#[derive(Debug, Clone, PartialEq)]
pub struct Demo {
    pub header: DemoHeader,
    pub records: Vec<DemoRecord>,
    /// The first unreadable part; the records before it are good.
    pub damage: Option<DemoError>,
    /// Bytes of the file that were read as good records (header included).
    pub good_bytes: u64,
}

impl Demo {
    /// Parses a whole file. A bad header is an error; a bad record ends the demo there,
    /// reported in `damage`, and keeps every record before it.
    pub fn parse(bytes: &[u8]) -> Result<Demo, DemoError> {
        if bytes.len() < DEMO_MAGIC.len() || bytes[..DEMO_MAGIC.len()] != DEMO_MAGIC {
            return Err(DemoError::NotADemo);
        }
        if bytes.len() < 12 {
            return Err(DemoError::Truncated {
                offset: 8,
                what: "header",
                missing: (12 - bytes.len()) as u64,
            });
        }
        let found = u32_at(bytes, 8);
        if found != DEMO_FORMAT_VERSION {
            return Err(DemoError::Format { found });
        }
        let (payload, mut at) = framed(bytes, 12, "header")?;
        let header: DemoHeader =
            postcard::from_bytes(payload).map_err(|e| DemoError::Malformed {
                offset: 12,
                what: "header",
                detail: e.to_string(),
            })?;
        let mut records: Vec<DemoRecord> = Vec::new();
        let mut damage = None;
        while at < bytes.len() {
            let record = framed(bytes, at, "record").and_then(|(payload, end)| {
                let r: DemoRecord =
                    postcard::from_bytes(payload).map_err(|e| DemoError::Malformed {
                        offset: at as u64,
                        what: "record",
                        detail: e.to_string(),
                    })?;
                if let Some(prev) = records.last()
                    && r.tick <= prev.tick
                {
                    return Err(DemoError::OutOfOrder {
                        offset: at as u64,
                        tick: r.tick,
                        previous: prev.tick,
                    });
                }
                Ok((r, end))
            });
            match record {
                Ok((r, end)) => {
                    records.push(r);
                    at = end;
                }
                Err(e) => {
                    damage = Some(e);
                    break;
                }
            }
        }
        Ok(Demo {
            header,
            records,
            damage,
            good_bytes: at as u64,
        })
    }

    /// Indices of the keyframe records (the seek points), in tick order.
    pub fn keyframes(&self) -> impl Iterator<Item = usize> + '_ {
        self.records
            .iter()
            .enumerate()
            .filter(|(_, r)| r.keyframe)
            .map(|(i, _)| i)
    }

    /// The keyframe record to start from to show `tick`: the last one at or before it (the
    /// first keyframe when `tick` is earlier).
    pub fn keyframe_for(&self, tick: u32) -> Option<usize> {
        let mut best = None;
        for i in self.keyframes() {
            if self.records[i].tick <= tick || best.is_none() {
                best = Some(i);
            } else {
                break;
            }
        }
        best
    }

    /// The first and last recorded ticks.
    pub fn span(&self) -> Option<(u32, u32)> {
        Some((self.records.first()?.tick, self.records.last()?.tick))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::MovementParams;

    fn header() -> DemoHeader {
        DemoHeader {
            welcome: Welcome {
                version: crate::messages::PROTOCOL_VERSION,
                client: 0,
                player: NOBODY,
                tick_rate: 60,
                snapshot_rate: 30,
                tick: 100,
                map: "arena.glb".into(),
                map_digest: "ab".repeat(32),
                bounds_min: [-10.0; 3],
                bounds_max: [10.0; 3],
                max_input_rate: 0,
                movement: MovementParams {
                    gravity: 9.8,
                    walk_speed: 1.0,
                    run_speed: 2.0,
                    accel: 1.0,
                    air_accel: 1.0,
                    friction: 1.0,
                    jump_speed: 1.0,
                    radii: [0.4, 0.9, 0.4],
                    max_slope_deg: 45.0,
                    edge_support: 0.5,
                    skin: 0.01,
                    snap_distance: 0.2,
                    max_slides: 4,
                    eye_height: 0.7,
                },
            },
            start_tick: 100,
            keyframe_every: 300,
            marked: Some(EntityId::new(3, 1)),
            note: "test".into(),
        }
    }

    fn file(records: u32) -> Vec<u8> {
        let mut bytes = encode_header(&header()).unwrap();
        for i in 0..records {
            let r = DemoRecord {
                tick: 100 + 2 * i,
                keyframe: i % 5 == 0,
                catalog: vec![i as u8; 3],
                stream: vec![1, 2, 3],
                datagrams: vec![vec![i as u8; 40], vec![7; 10]],
            };
            encode_record(&r, &mut bytes).unwrap();
        }
        bytes
    }

    #[test]
    fn crc_is_the_ieee_one() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn a_file_round_trips_and_indexes_its_keyframes() {
        let demo = Demo::parse(&file(12)).unwrap();
        assert_eq!(demo.header, header());
        assert_eq!(demo.records.len(), 12);
        assert_eq!(demo.damage, None);
        assert_eq!(demo.keyframes().collect::<Vec<_>>(), vec![0, 5, 10]);
        assert_eq!(demo.keyframe_for(0), Some(0));
        assert_eq!(demo.keyframe_for(109), Some(0));
        assert_eq!(demo.keyframe_for(110), Some(5));
        assert_eq!(demo.keyframe_for(10_000), Some(10));
        assert_eq!(demo.span(), Some((100, 122)));
    }

    #[test]
    fn every_truncation_keeps_the_good_prefix_and_names_the_offset() {
        let bytes = file(6);
        let whole = Demo::parse(&bytes).unwrap();
        let header_end = encode_header(&header()).unwrap().len();
        for cut in 0..bytes.len() {
            match Demo::parse(&bytes[..cut]) {
                Err(e) => assert!(cut < header_end, "cut {cut}: {e}"),
                Ok(d) => {
                    assert!(cut >= header_end);
                    assert_eq!(d.records[..], whole.records[..d.records.len()]);
                    assert!(d.good_bytes as usize <= cut);
                    if (d.good_bytes as usize) < cut {
                        let e = d.damage.expect("a torn record is reported");
                        assert_eq!(e.offset(), Some(d.good_bytes), "{e}");
                        assert!(e.to_string().contains(&format!("byte {}", d.good_bytes)));
                    } else {
                        assert_eq!(d.damage, None);
                    }
                }
            }
        }
    }

    #[test]
    fn a_flipped_bit_is_caught_at_its_record() {
        let bytes = file(6);
        let whole = Demo::parse(&bytes).unwrap();
        let header_end = encode_header(&header()).unwrap().len();
        for at in header_end..bytes.len() {
            let mut bad = bytes.clone();
            bad[at] ^= 0x10;
            let d = Demo::parse(&bad).unwrap();
            let e = d.damage.clone().expect("corruption is reported");
            let off = e.offset().unwrap() as usize;
            assert!(off <= at, "{e} for a flip at {at}");
            assert_eq!(d.records[..], whole.records[..d.records.len()]);
        }
    }

    #[test]
    fn bad_headers_are_errors() {
        assert_eq!(Demo::parse(b"PK\x03\x04"), Err(DemoError::NotADemo));
        let mut bytes = file(1);
        bytes[8] = 9;
        assert_eq!(Demo::parse(&bytes), Err(DemoError::Format { found: 9 }));
        let mut bytes = file(1);
        bytes[12..16].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(matches!(
            Demo::parse(&bytes),
            Err(DemoError::TooLarge { offset: 12, .. })
        ));
    }

    #[test]
    fn ticks_must_increase() {
        let mut bytes = encode_header(&header()).unwrap();
        for tick in [10, 12, 12] {
            let r = DemoRecord {
                tick,
                ..DemoRecord::default()
            };
            encode_record(&r, &mut bytes).unwrap();
        }
        let d = Demo::parse(&bytes).unwrap();
        assert_eq!(d.records.len(), 2);
        assert!(matches!(
            d.damage,
            Some(DemoError::OutOfOrder {
                tick: 12,
                previous: 12,
                ..
            })
        ));
    }
}
