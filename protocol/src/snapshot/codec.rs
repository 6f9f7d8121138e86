//! One snapshot datagram ("part"): a fixed 19-byte header and bit-packed entries for the entity
//! index range `[first_index, end_index)`. An entity of the range that has no entry is unchanged
//! from the baseline; with no baseline (a keyframe) every entity of the range has an entry.
//!
//! Header (little-endian): tag `0xD5`, tick u32, baseline age u16 (ticks back to the baseline;
//! 0 = keyframe), part u8, parts u8, first index u32, end index u32 (`u32::MAX` = open), entry
//! count u16. Entries, in index order:
//! - index gap (exp-Golomb): from `first_index` for the first entry, from previous + 1 after;
//! - kind (delta parts only): `0` update, `10` enter, `11` leave;
//! - enter: generation (exp-Golomb), position (absolute, per-axis fixed bits), rotation,
//!   velocity (three signed codes), animation (`0` = none/idle since tick 0, or `1` + 4-bit
//!   index + exp-Golomb age in ticks);
//! - update: 4 presence bits (position, rotation, velocity, animation), then for each present
//!   field: position as the residual from dead reckoning the baseline by its velocity over the
//!   baseline age (three signed codes), rotation (`1` + signed heading step delta when both are
//!   headings, `1` + absolute heading, or `0` + smallest-three), velocity as signed deltas,
//!   animation as for enter;
//! - leave: nothing more.

use super::bits::{BitError, BitReader, BitWriter};
use super::quant::{ANIMATION_BITS, MAX_VELOCITY_UNITS, QRot, QState, ROT_BITS, YAW_BITS};
use super::{CodecConfig, EntityState, Frame, SnapshotHistory};
use crate::EntityId;

/// First byte of every snapshot datagram (server → client datagrams are told apart by it).
pub const SNAPSHOT_TAG: u8 = 0xD5;
/// Bytes of the fixed header.
pub const HEADER_LEN: usize = 19;
/// Smallest `max_payload` the encoder accepts: the header plus the largest possible entry.
pub const MIN_PAYLOAD: usize = 96;
const YAW_STEPS: i32 = 1 << YAW_BITS;

/// The fixed header of one part.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PartHeader {
    pub tick: u32,
    /// Tick of the baseline this part is a delta against; `None` for a keyframe.
    pub baseline_tick: Option<u32>,
    pub part: u8,
    pub parts: u8,
    pub first_index: u32,
    /// Exclusive; `u32::MAX` for the last part.
    pub end_index: u32,
    pub entries: u16,
}

/// Why a snapshot could not be encoded (a server bug, never peer input).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    #[error("entities must be sorted by strictly increasing index (at index {0})")]
    Unsorted(u32),
    #[error("baseline tick {baseline} is not older than tick {tick}")]
    BaselineNotOlder { tick: u32, baseline: u32 },
    #[error("max payload {0} bytes is below the minimum of {MIN_PAYLOAD}")]
    PayloadTooSmall(usize),
    #[error("the snapshot needs more than 255 datagrams")]
    TooManyParts,
    #[error("animation index {0} does not fit {ANIMATION_BITS} bits")]
    Animation(u8),
}

/// Why a datagram was rejected. Peer input: count it and drop the datagram.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("datagram shorter than the {HEADER_LEN}-byte snapshot header")]
    ShortHeader,
    #[error("not a snapshot datagram (tag {0:#04x})")]
    WrongTag(u8),
    #[error("bad header: {0}")]
    BadHeader(&'static str),
    #[error("entry bits end early")]
    Truncated,
    #[error("malformed entry: {0}")]
    Malformed(&'static str),
    #[error("baseline tick {0} is not held (too old, or never completed)")]
    UnknownBaseline(u32),
    #[error("tick {0} is not newer than the newest complete frame")]
    Stale(u32),
    #[error("part {part} of tick {tick} was already received")]
    Duplicate { tick: u32, part: u8 },
    #[error("parts of tick {0} disagree about the baseline or part count")]
    Inconsistent(u32),
}

impl From<BitError> for DecodeError {
    fn from(e: BitError) -> Self {
        match e {
            BitError::Truncated => DecodeError::Truncated,
            BitError::CodeTooLong => DecodeError::Malformed("over-long variable-length code"),
        }
    }
}

/// Sizes of one encoded snapshot.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EncodeStats {
    pub datagrams: usize,
    /// Total bytes, headers included.
    pub bytes: usize,
    /// Entries written (entities that changed, entered or left).
    pub entries: usize,
    /// Bits of the entries alone (no headers, no padding).
    pub entry_bits: usize,
    pub keyframe: bool,
}

/// Reads the fixed header without decoding entries.
pub fn peek_header(datagram: &[u8]) -> Result<PartHeader, DecodeError> {
    if datagram.is_empty() {
        return Err(DecodeError::ShortHeader);
    }
    if datagram[0] != SNAPSHOT_TAG {
        return Err(DecodeError::WrongTag(datagram[0]));
    }
    if datagram.len() < HEADER_LEN {
        return Err(DecodeError::ShortHeader);
    }
    let u32_at = |at: usize| u32::from_le_bytes(datagram[at..at + 4].try_into().expect("4 bytes"));
    let tick = u32_at(1);
    let age = u16::from_le_bytes([datagram[5], datagram[6]]);
    let part = datagram[7];
    let parts = datagram[8];
    let first_index = u32_at(9);
    let end_index = u32_at(13);
    let entries = u16::from_le_bytes([datagram[17], datagram[18]]);
    if parts == 0 || part >= parts {
        return Err(DecodeError::BadHeader("part index outside the part count"));
    }
    if first_index >= end_index {
        return Err(DecodeError::BadHeader("empty or inverted index range"));
    }
    if (part == 0) != (first_index == 0) {
        return Err(DecodeError::BadHeader(
            "only the first part starts at index 0",
        ));
    }
    if (part + 1 == parts) != (end_index == u32::MAX) {
        return Err(DecodeError::BadHeader("only the last part is open-ended"));
    }
    let baseline_tick = match age {
        0 => None,
        age => Some(
            tick.checked_sub(u32::from(age))
                .ok_or(DecodeError::BadHeader("baseline before tick 0"))?,
        ),
    };
    Ok(PartHeader {
        tick,
        baseline_tick,
        part,
        parts,
        first_index,
        end_index,
        entries,
    })
}

fn write_header(buf: &mut [u8], h: &PartHeader) {
    buf[0] = SNAPSHOT_TAG;
    buf[1..5].copy_from_slice(&h.tick.to_le_bytes());
    let age = h.baseline_tick.map_or(0, |b| (h.tick - b) as u16);
    buf[5..7].copy_from_slice(&age.to_le_bytes());
    buf[7] = h.part;
    buf[8] = h.parts;
    buf[9..13].copy_from_slice(&h.first_index.to_le_bytes());
    buf[13..17].copy_from_slice(&h.end_index.to_le_bytes());
    buf[17..19].copy_from_slice(&h.entries.to_le_bytes());
}

/// What changes for one index between baseline and current.
#[derive(Clone, Copy)]
enum Change<'a> {
    Enter(EntityId, &'a QState),
    Update(&'a QState, &'a QState),
    Leave,
}

/// Which change, before the states it refers to are borrowed.
#[derive(Clone, Copy)]
enum Pending {
    Enter(EntityId),
    /// The baseline's grid state is cached at this position, or was computed.
    Update(Option<usize>),
    Leave,
}

/// Writes one entry's kind and body (not the index gap).
#[inline]
fn write_body(
    w: &mut BitWriter,
    cfg: &CodecConfig,
    tick: u32,
    age: u32,
    delta: bool,
    change: Change<'_>,
) {
    match change {
        Change::Enter(id, q) => {
            if delta {
                w.write(0b01, 2); // `1` then `0`, LSB first
            }
            w.write_unsigned(id.generation);
            for (cell, bits) in q.position.into_iter().zip(cfg.axis_bits()) {
                w.write(u64::from(cell), bits);
            }
            write_rotation(w, None, q.rotation);
            for v in q.velocity {
                w.write_signed(v);
            }
            write_animation(w, tick, q);
        }
        Change::Leave => w.write(0b11, 2),
        Change::Update(b, c) => {
            w.write_bool(false);
            let pos = b.position != c.position;
            let rot = b.rotation != c.rotation;
            let vel = b.velocity != c.velocity;
            let anim = b.animation != c.animation || b.animation_start != c.animation_start;
            w.write(
                u64::from(pos) | u64::from(rot) << 1 | u64::from(vel) << 2 | u64::from(anim) << 3,
                4,
            );
            if pos {
                let predicted = cfg.predict(b.position, b.velocity, age);
                for (cell, guess) in c.position.into_iter().zip(predicted) {
                    w.write_signed((i64::from(cell) - guess) as i32);
                }
            }
            if rot {
                write_rotation(w, Some(b.rotation), c.rotation);
            }
            if vel {
                for axis in 0..3 {
                    w.write_signed(c.velocity[axis] - b.velocity[axis]);
                }
            }
            if anim {
                write_animation_fields(w, tick, c);
            }
        }
    }
}

#[inline]
fn write_rotation(w: &mut BitWriter, base: Option<QRot>, rot: QRot) {
    match rot {
        QRot::Yaw(steps) => {
            w.write_bool(true);
            if let Some(QRot::Yaw(from)) = base {
                let d = (i32::from(steps) - i32::from(from)).rem_euclid(YAW_STEPS);
                let d = if d >= YAW_STEPS / 2 { d - YAW_STEPS } else { d };
                w.write_signed(d);
            } else {
                w.write(u64::from(steps), YAW_BITS);
            }
        }
        QRot::General { largest, rest } => {
            w.write_bool(false);
            w.write(u64::from(largest), 2);
            for r in rest {
                w.write(u64::from(r), ROT_BITS);
            }
        }
    }
}

#[inline]
fn write_animation(w: &mut BitWriter, tick: u32, q: &QState) {
    if q.animation == 0 && q.animation_start == 0 {
        w.write_bool(false);
    } else {
        w.write_bool(true);
        write_animation_fields(w, tick, q);
    }
}

#[inline]
fn write_animation_fields(w: &mut BitWriter, tick: u32, q: &QState) {
    w.write(u64::from(q.animation), ANIMATION_BITS);
    w.write_unsigned(tick.saturating_sub(q.animation_start));
}

/// Reusable snapshot encoder: holds scratch space so encoding allocates nothing once warm.
#[derive(Debug, Default)]
pub struct SnapshotEncoder {
    spare: Vec<Vec<u8>>,
    /// Grid states of the world's entities by slot index, from [`SnapshotEncoder::prepare`].
    /// An entry is used only when the state it was computed from is bit-identical to the one
    /// being encoded, so stale entries are harmless.
    memo: Vec<Option<(EntityState, QState)>>,
    memo_cfg: Option<CodecConfig>,
}

/// Slots beyond this are not memoised (they are quantised on every use instead).
const MAX_MEMO: usize = 1 << 20;

fn fresh_part(spare: &mut Vec<Vec<u8>>) -> BitWriter {
    let mut buf = spare.pop().unwrap_or_default();
    buf.clear();
    buf.resize(HEADER_LEN, 0);
    BitWriter::new(buf)
}

/// Checks the order the encoder relies on, for the entity just taken from a frame.
#[inline]
fn check_order(previous: &mut Option<u32>, e: &EntityState) -> Result<(), EncodeError> {
    if previous.is_some_and(|p| e.id.index <= p) {
        return Err(EncodeError::Unsorted(e.id.index));
    }
    *previous = Some(e.id.index);
    Ok(())
}

/// Puts `e` on the grid into `out` (from the memo when it holds this exact state). Writes in
/// place rather than returning the state: moving it through a `Result` costs more than
/// quantising on this path.
#[inline(always)]
fn grid(
    memo: &[Option<(EntityState, QState)>],
    cfg: &CodecConfig,
    e: &EntityState,
    out: &mut QState,
) -> Result<(), EncodeError> {
    if u32::from(e.animation) >= 1 << ANIMATION_BITS {
        return Err(EncodeError::Animation(e.animation));
    }
    *out = memo_grid(memo, cfg, e);
    Ok(())
}

/// The memo when it was prepared with `cfg`, else nothing.
fn memo_for<'m>(
    memo: &'m [Option<(EntityState, QState)>],
    prepared: Option<&CodecConfig>,
    cfg: &CodecConfig,
) -> &'m [Option<(EntityState, QState)>] {
    if prepared == Some(cfg) { memo } else { &[] }
}

/// `e` on the grid, from the memo when it holds this exact state.
#[inline(always)]
fn memo_grid(memo: &[Option<(EntityState, QState)>], cfg: &CodecConfig, e: &EntityState) -> QState {
    match memo.get(e.id.index as usize) {
        Some(Some((state, q))) if state == e => *q,
        _ => cfg.to_grid(e),
    }
}

impl SnapshotEncoder {
    pub fn new() -> Self {
        Self::default()
    }

    /// Quantises the world's entity states once per snapshot tick, before encoding it for each
    /// client: per-client frames built from these states then skip the quantisation. Optional
    /// (encoding is the same without it, only slower); `cfg` must be the one encoding uses.
    pub fn prepare<'s>(
        &mut self,
        cfg: &CodecConfig,
        states: impl IntoIterator<Item = &'s EntityState>,
    ) {
        if self.memo_cfg.as_ref() != Some(cfg) {
            self.memo.clear();
            self.memo_cfg = Some(cfg.clone());
        }
        for s in states {
            let index = s.id.index as usize;
            if index >= MAX_MEMO {
                continue;
            }
            if index >= self.memo.len() {
                self.memo.resize(index + 1, None);
            }
            self.memo[index] = Some((*s, cfg.to_grid(s)));
        }
    }

    /// Encodes `current` as a delta against `baseline` (`None`, or a baseline more than
    /// `u16::MAX` ticks old: a keyframe) into datagrams of at most `max_payload` bytes, split by
    /// entity index ranges. Entities equal on the grid to their baseline cost nothing; baseline
    /// entities missing from `current` are sent as leaving. `out` is cleared first (its buffers
    /// are reused).
    pub fn encode(
        &mut self,
        cfg: &CodecConfig,
        current: &Frame,
        baseline: Option<&Frame>,
        max_payload: usize,
        out: &mut Vec<Vec<u8>>,
    ) -> Result<EncodeStats, EncodeError> {
        self.encode_inner(
            cfg,
            current,
            baseline.map(|b| (b, None)),
            None,
            max_payload,
            out,
        )
    }

    /// [`encode`](Self::encode) against the client's history: the baseline is the history's
    /// acked frame, and `frame` is recorded in it afterwards, together with its grid states so
    /// that the next delta does not quantise the baseline again (the fast path a server uses).
    pub fn encode_recorded(
        &mut self,
        cfg: &CodecConfig,
        frame: Frame,
        history: &mut SnapshotHistory,
        max_payload: usize,
        out: &mut Vec<Vec<u8>>,
    ) -> Result<EncodeStats, EncodeError> {
        let mut grid = history.take_spare_grid();
        let baseline = history.baseline_recorded().map(|r| (&r.frame, r.grid()));
        let stats = self.encode_inner(cfg, &frame, baseline, Some(&mut grid), max_payload, out)?;
        history.record_with_grid(frame, grid);
        Ok(stats)
    }

    fn encode_inner(
        &mut self,
        cfg: &CodecConfig,
        current: &Frame,
        baseline: Option<(&Frame, Option<&[QState]>)>,
        mut cur_grid: Option<&mut Vec<QState>>,
        max_payload: usize,
        out: &mut Vec<Vec<u8>>,
    ) -> Result<EncodeStats, EncodeError> {
        if max_payload < MIN_PAYLOAD {
            return Err(EncodeError::PayloadTooSmall(max_payload));
        }
        let memo = memo_for(&self.memo, self.memo_cfg.as_ref(), cfg);
        let tick = current.tick;
        let (baseline, base_grid) = match baseline {
            Some((b, _)) if b.tick >= tick => {
                return Err(EncodeError::BaselineNotOlder {
                    tick,
                    baseline: b.tick,
                });
            }
            Some((b, _)) if tick - b.tick > u32::from(u16::MAX) => (None, None),
            Some((b, grid)) => (Some(b), grid),
            None => (None, None),
        };
        let mut keep = |q: QState| {
            if let Some(g) = cur_grid.as_deref_mut() {
                g.push(q);
            }
        };
        let age = baseline.map_or(0, |b| tick - b.tick);
        let delta = baseline.is_some();
        let empty = Frame::default();
        let base_frame = baseline.unwrap_or(&empty);
        self.spare.append(out);

        let max_bits = max_payload * 8;
        let mut stats = EncodeStats {
            keyframe: !delta,
            ..EncodeStats::default()
        };
        let mut header = PartHeader {
            tick,
            baseline_tick: baseline.map(|b| b.tick),
            part: 0,
            parts: 0,
            first_index: 0,
            end_index: u32::MAX,
            entries: 0,
        };
        let mut w = fresh_part(&mut self.spare);
        let mut expected = 0u32;
        let (cur, base) = (&current.entities, &base_frame.entities);
        let (mut i, mut j) = (0, 0);
        let (mut last_cur, mut last_base) = (None, None);
        // Grid states of the entry being written (borrowed by `Change`).
        let mut qc = QState::default();
        let mut qb_computed = QState::default();
        loop {
            // The next index in merged order, and what changed there.
            let (index, kind) = match (cur.get(i), base.get(j)) {
                (None, None) => break,
                (Some(c), Some(b)) if c.id.index == b.id.index => {
                    check_order(&mut last_cur, c)?;
                    check_order(&mut last_base, b)?;
                    let cached = base_grid.map(|g| &g[j]);
                    let at = j;
                    i += 1;
                    j += 1;
                    // Bit-identical states (entities the server did not touch) skip the grid.
                    if c == b
                        && let Some(qb) = cached
                    {
                        keep(*qb);
                        continue;
                    }
                    grid(memo, cfg, c, &mut qc)?;
                    keep(qc);
                    if c.id.generation != b.id.generation {
                        (c.id.index, Pending::Enter(c.id))
                    } else {
                        match cached {
                            Some(qb) if *qb == qc => continue,
                            Some(_) => (c.id.index, Pending::Update(Some(at))),
                            None => {
                                grid(memo, cfg, b, &mut qb_computed)?;
                                if qb_computed == qc {
                                    continue;
                                }
                                (c.id.index, Pending::Update(None))
                            }
                        }
                    }
                }
                (Some(c), Some(b)) if b.id.index < c.id.index => {
                    check_order(&mut last_base, b)?;
                    j += 1;
                    (b.id.index, Pending::Leave)
                }
                (Some(c), _) => {
                    check_order(&mut last_cur, c)?;
                    i += 1;
                    grid(memo, cfg, c, &mut qc)?;
                    keep(qc);
                    (c.id.index, Pending::Enter(c.id))
                }
                (None, Some(b)) => {
                    check_order(&mut last_base, b)?;
                    j += 1;
                    (b.id.index, Pending::Leave)
                }
            };
            let change = match kind {
                Pending::Enter(id) => Change::Enter(id, &qc),
                Pending::Update(Some(at)) => Change::Update(&base_grid.expect("cached")[at], &qc),
                Pending::Update(None) => Change::Update(&qb_computed, &qc),
                Pending::Leave => Change::Leave,
            };
            let mark = w.checkpoint();
            w.write_unsigned(index - expected);
            write_body(&mut w, cfg, tick, age, delta, change);
            if (w.bit_len() > max_bits || header.entries == u16::MAX) && header.entries > 0 {
                // Close this part just before `index`; the entry opens the next one.
                w.rollback(mark);
                header.end_index = index;
                let mut buf = w.finish();
                write_header(&mut buf, &header);
                stats.bytes += buf.len();
                out.push(buf);
                if header.part == u8::MAX {
                    return Err(EncodeError::TooManyParts);
                }
                header.part += 1;
                header.first_index = index;
                header.end_index = u32::MAX;
                header.entries = 0;
                w = fresh_part(&mut self.spare);
                w.write_unsigned(0);
                write_body(&mut w, cfg, tick, age, delta, change);
                stats.entry_bits += w.bit_len() - HEADER_LEN * 8;
            } else {
                stats.entry_bits += w.bit_len() - mark.bits();
            }
            header.entries += 1;
            stats.entries += 1;
            expected = index + 1;
        }
        let mut buf = w.finish();
        write_header(&mut buf, &header);
        stats.bytes += buf.len();
        out.push(buf);
        let parts = out.len() as u8;
        for d in out.iter_mut() {
            d[8] = parts;
        }
        stats.datagrams = out.len();
        Ok(stats)
    }

    /// Bits the entry for `cur` would take against `base` (`None`, or another generation:
    /// entering view) in a snapshot at `tick` against a baseline at `baseline_tick`, assuming
    /// an index gap of zero. Zero when nothing changed on the grid. For budget planning.
    pub fn entry_bits(
        &mut self,
        cfg: &CodecConfig,
        tick: u32,
        baseline_tick: Option<u32>,
        base: Option<&EntityState>,
        cur: &EntityState,
    ) -> u32 {
        let memo = memo_for(&self.memo, self.memo_cfg.as_ref(), cfg);
        let on_grid = |e: &EntityState| memo_grid(memo, cfg, e);
        let qc = on_grid(cur);
        let age = baseline_tick.map_or(0, |b| tick.saturating_sub(b));
        let delta = baseline_tick.is_some();
        let qb = match base {
            Some(b) if b.id == cur.id => Some(on_grid(b)),
            _ => None,
        };
        let change = match &qb {
            Some(qb) if *qb == qc => return 0,
            Some(qb) => Change::Update(qb, &qc),
            None => Change::Enter(cur.id, &qc),
        };
        let mut w = fresh_part(&mut self.spare);
        let start = w.bit_len();
        w.write_unsigned(0);
        write_body(&mut w, cfg, tick, age, delta, change);
        let bits = w.bit_len() - start;
        self.spare.push(w.finish());
        bits as u32
    }
}

/// Decodes one part against its baseline (which must be the frame the header names, or `None`
/// for a keyframe), appending the states of every entity in the part's index range to `out`
/// in index order: entries applied, unchanged baseline entities copied, leavers dropped.
pub fn decode_part(
    cfg: &CodecConfig,
    datagram: &[u8],
    baseline: Option<&Frame>,
    out: &mut Vec<EntityState>,
) -> Result<PartHeader, DecodeError> {
    let header = peek_header(datagram)?;
    match (header.baseline_tick, baseline) {
        (None, None) => {}
        (Some(t), Some(b)) if b.tick == t => {}
        (Some(t), _) => return Err(DecodeError::UnknownBaseline(t)),
        (None, Some(_)) => {
            return Err(DecodeError::BadHeader(
                "keyframe decoded against a baseline",
            ));
        }
    }
    let delta = baseline.is_some();
    let tick = header.tick;
    let age = header.baseline_tick.map_or(0, |b| tick - b);
    let empty: &[EntityState] = &[];
    let base = baseline.map_or(empty, |b| {
        let lo = b
            .entities
            .partition_point(|e| e.id.index < header.first_index);
        let hi = b
            .entities
            .partition_point(|e| e.id.index < header.end_index);
        &b.entities[lo..hi]
    });
    let mut r = BitReader::new(&datagram[HEADER_LEN..]);
    let mut next_base = 0;
    let mut expected = u64::from(header.first_index);
    for _ in 0..header.entries {
        let index = expected + u64::from(r.read_unsigned()?);
        if index >= u64::from(header.end_index) {
            return Err(DecodeError::Malformed(
                "entry index outside the part's range",
            ));
        }
        let index = index as u32;
        while next_base < base.len() && base[next_base].id.index < index {
            out.push(base[next_base]);
            next_base += 1;
        }
        let at_base = base.get(next_base).filter(|b| b.id.index == index);
        let kind = if !delta || r.read_bool()? {
            if !delta || !r.read_bool()? {
                Kind::Enter
            } else {
                Kind::Leave
            }
        } else {
            Kind::Update
        };
        match kind {
            Kind::Enter => {
                let generation = r.read_unsigned()?;
                let bits = cfg.axis_bits();
                let mut position = [0u32; 3];
                for axis in 0..3 {
                    position[axis] = r.read(bits[axis])? as u32;
                }
                let rotation = read_rotation(&mut r, None)?;
                let mut velocity = [0i32; 3];
                for v in &mut velocity {
                    *v = check_velocity(r.read_signed()?)?;
                }
                let (animation, animation_start) = if r.read_bool()? {
                    read_animation(&mut r, tick)?
                } else {
                    (0, 0)
                };
                let q = QState {
                    position,
                    rotation,
                    velocity,
                    animation,
                    animation_start,
                };
                out.push(cfg.from_grid(EntityId::new(index, generation), &q));
            }
            Kind::Leave => {
                if at_base.is_none() {
                    return Err(DecodeError::Malformed(
                        "leave for an entity not in the baseline",
                    ));
                }
            }
            Kind::Update => {
                let Some(b) = at_base else {
                    return Err(DecodeError::Malformed(
                        "update for an entity not in the baseline",
                    ));
                };
                let qb = cfg.to_grid(b);
                let mut q = qb;
                let mask = r.read(4)?;
                if mask == 0 {
                    return Err(DecodeError::Malformed("update that changes nothing"));
                }
                if mask & 1 != 0 {
                    let predicted = cfg.predict(qb.position, qb.velocity, age);
                    let max = cfg.axis_max();
                    for axis in 0..3 {
                        let p = predicted[axis] + i64::from(r.read_signed()?);
                        if !(0..=i64::from(max[axis])).contains(&p) {
                            return Err(DecodeError::Malformed("position outside the map grid"));
                        }
                        q.position[axis] = p as u32;
                    }
                }
                if mask & 2 != 0 {
                    q.rotation = read_rotation(&mut r, Some(qb.rotation))?;
                }
                if mask & 4 != 0 {
                    for axis in 0..3 {
                        let v = i64::from(qb.velocity[axis]) + i64::from(r.read_signed()?);
                        q.velocity[axis] = check_velocity(i32::try_from(v).unwrap_or(i32::MAX))?;
                    }
                }
                if mask & 8 != 0 {
                    (q.animation, q.animation_start) = read_animation(&mut r, tick)?;
                }
                out.push(cfg.from_grid(b.id, &q));
            }
        }
        if at_base.is_some() {
            next_base += 1;
        }
        expected = u64::from(index) + 1;
    }
    out.extend_from_slice(&base[next_base..]);
    if r.remaining_bits() >= 8 {
        return Err(DecodeError::Malformed("bytes after the last entry"));
    }
    Ok(header)
}

enum Kind {
    Enter,
    Update,
    Leave,
}

fn check_velocity(v: i32) -> Result<i32, DecodeError> {
    // `unsigned_abs`: a hostile stream can carry i32::MIN, whose `abs` overflows.
    if v.unsigned_abs() > MAX_VELOCITY_UNITS.unsigned_abs() {
        Err(DecodeError::Malformed("velocity beyond the codec's range"))
    } else {
        Ok(v)
    }
}

fn read_rotation(r: &mut BitReader<'_>, base: Option<QRot>) -> Result<QRot, DecodeError> {
    if r.read_bool()? {
        if let Some(QRot::Yaw(from)) = base {
            let d = r.read_signed()?;
            if d.unsigned_abs() > (YAW_STEPS / 2).unsigned_abs() {
                return Err(DecodeError::Malformed("heading delta beyond half a turn"));
            }
            Ok(QRot::Yaw((i32::from(from) + d).rem_euclid(YAW_STEPS) as u16))
        } else {
            Ok(QRot::Yaw(r.read(YAW_BITS)? as u16))
        }
    } else {
        let largest = r.read(2)? as u8;
        let mut rest = [0u16; 3];
        for c in &mut rest {
            *c = r.read(ROT_BITS)? as u16;
        }
        Ok(QRot::General { largest, rest })
    }
}

fn read_animation(r: &mut BitReader<'_>, tick: u32) -> Result<(u8, u32), DecodeError> {
    let animation = r.read(ANIMATION_BITS)? as u8;
    let age = r.read_unsigned()?;
    let start = tick
        .checked_sub(age)
        .ok_or(DecodeError::Malformed("animation started before tick 0"))?;
    Ok((animation, start))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hostile stream can carry any i32 a signed code holds, i32::MIN included, whose `abs`
    /// overflows (found by the snapshot fuzz target; its input is in the committed corpus as
    /// `regression-velocity-i32-min`).
    #[test]
    fn extreme_velocities_and_heading_deltas_are_errors_not_overflows() {
        for v in [
            i32::MIN,
            i32::MIN + 1,
            -MAX_VELOCITY_UNITS - 1,
            MAX_VELOCITY_UNITS + 1,
            i32::MAX,
        ] {
            assert!(check_velocity(v).is_err(), "{v}");
        }
        for v in [-MAX_VELOCITY_UNITS, 0, MAX_VELOCITY_UNITS] {
            assert_eq!(check_velocity(v).ok(), Some(v));
        }
    }
}
