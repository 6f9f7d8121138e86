//! The snapshot codec as a client meets it. The first byte picks the codec settings (a tick
//! rate dividing 60, one that does not, and a map at the grid's size limit); the rest is
//! records whose bytes are datagrams: each goes to `peek_header`, to `decode_part` against the
//! baseline it names when that is the valid baseline held here (tick 100), and to a
//! `FrameAssembler` that already holds that baseline, so deltas, keyframes and every error path
//! are reachable. Asserted: no panic; every decoded part and completed frame is sorted by
//! index, inside the part's index range, finite, with an animation that fits its bits and
//! started no later than its tick; the assembler counts every datagram it was given.

use engine_protocol::EntityId;
use engine_protocol::snapshot::{
    CodecConfig, EntityState, Frame, FrameAssembler, SnapshotEncoder, decode_part, peek_header,
};
use glam::{Quat, Vec3};

use crate::records::Records;

/// Tick of the baseline frame every assembler starts with.
pub const BASELINE_TICK: u32 = 100;
/// Largest part the baseline and the seeds are encoded into (several parts per frame).
pub const SEED_PAYLOAD: usize = 160;

/// Codec settings selected by the input's first byte.
pub fn codec(select: u8) -> CodecConfig {
    match select % 3 {
        0 => CodecConfig::new(
            Vec3::new(-64.0, -8.0, -64.0),
            Vec3::new(64.0, 24.0, 64.0),
            60,
        ),
        1 => CodecConfig::new(Vec3::new(-30.0, 0.0, -30.0), Vec3::new(30.0, 10.0, 30.0), 7),
        _ => CodecConfig::new(Vec3::splat(-32000.0), Vec3::splat(32000.0), 1000),
    }
}

/// A world of 24 entities with every kind of state the codec distinguishes: heading-only and
/// full rotations, moving and still, animated and idle.
pub fn world_frame(tick: u32, drift: f32) -> Frame {
    let entities = (0..24u32)
        .map(|i| {
            let f = i as f32;
            let rotation = if i % 3 == 0 {
                Quat::from_rotation_x(0.3 * f) * Quat::from_rotation_z(0.1)
            } else {
                Quat::from_rotation_y(0.25 * f + drift)
            };
            EntityState {
                id: EntityId::new(2 * i + (i / 8) * 5, i % 4),
                position: Vec3::new(f * 2.0 - 20.0 + drift, (f * 0.37) % 6.0, 15.0 - f + drift),
                rotation,
                velocity: if i % 2 == 0 {
                    Vec3::new(3.0, 0.0, -1.5)
                } else {
                    Vec3::ZERO
                },
                animation: (i % 6) as u8,
                animation_start: tick.saturating_sub(i * 3),
            }
        })
        .collect();
    Frame { tick, entities }
}

/// The datagrams of `frame` as a delta against `baseline` (a keyframe without one).
pub fn encode(cfg: &CodecConfig, frame: &Frame, baseline: Option<&Frame>) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    SnapshotEncoder::new()
        .encode(cfg, frame, baseline, SEED_PAYLOAD, &mut out)
        .expect("the seed world encodes");
    out
}

fn check_states(states: &[EntityState], tick: u32, range: (u32, u32)) {
    for w in states.windows(2) {
        assert!(w[0].id.index < w[1].id.index, "states out of index order");
    }
    for s in states {
        assert!(
            range.0 <= s.id.index && s.id.index < range.1,
            "entity {} outside the part's range {range:?}",
            s.id
        );
        assert!(
            s.position.is_finite() && s.rotation.is_finite() && s.velocity.is_finite(),
            "non-finite decoded state {s:?}"
        );
        assert!(
            s.animation < 16,
            "animation {} does not fit 4 bits",
            s.animation
        );
        assert!(
            s.animation_start <= tick,
            "animation starts after tick {tick}: {s:?}"
        );
    }
}

pub fn run(data: &[u8]) {
    let Some((&select, data)) = data.split_first() else {
        return;
    };
    let cfg = codec(select);
    let mut assembler = FrameAssembler::new(32);
    for part in encode(&cfg, &world_frame(BASELINE_TICK, 0.0), None) {
        assembler.push(&cfg, &part).expect("the baseline assembles");
    }
    let baseline = assembler
        .latest()
        .expect("the baseline is complete")
        .clone();
    assert_eq!(baseline.tick, BASELINE_TICK);
    let given = assembler.stats().datagrams;
    let mut out = Vec::new();
    let mut pushed = 0;
    for record in Records::new(data) {
        let bytes = record.bytes;
        if let Ok(header) = peek_header(bytes) {
            let against = match header.baseline_tick {
                None => Some(None),
                Some(t) if t == baseline.tick => Some(Some(&baseline)),
                Some(_) => None,
            };
            if let Some(against) = against {
                out.clear();
                if let Ok(h) = decode_part(&cfg, bytes, against, &mut out) {
                    assert_eq!(h, header, "decode_part read another header");
                    check_states(&out, h.tick, (h.first_index, h.end_index));
                }
            }
        }
        pushed += 1;
        if let Ok(Some(frame)) = assembler.push(&cfg, bytes) {
            check_states(&frame.entities, frame.tick, (0, u32::MAX));
        }
        assert_eq!(
            assembler.stats().datagrams,
            given + pushed,
            "a datagram went uncounted"
        );
    }
}
