//! Snapshot codec benchmark: bytes per moving entity (keyframe, delta, unchanged) against naive
//! postcard of full f32 transforms in the same run, and encode cost per entity per client.
//! Prints `RESULT <name> <value>` lines.
//!
//! The moving population is 256 walkers on the default arena's bounds: they steer toward a new
//! random heading every ~2 s, accelerate smoothly, face their velocity and switch between walk
//! and run animations, stepped at 60 Hz; snapshots go out at 30 Hz and the client's ack lags
//! the way a 100 ms round trip makes it (the baseline is 3 snapshots old).

#![allow(clippy::print_stdout, reason = "a bench binary reports on stdout")]

use std::hint::black_box;
use std::time::Instant;

use engine_protocol::EntityId;
use engine_protocol::snapshot::{
    CodecConfig, EntityState, Frame, SnapshotEncoder, SnapshotHistory,
};
use glam::{Quat, Vec3};

const ENTITIES: u32 = 256;
const TICK_RATE: u32 = 60;
const SNAPSHOT_EVERY: u32 = 2;
const ACK_LAG: usize = 3;

struct Walkers {
    state: u64,
    entities: Vec<(EntityState, Vec3)>,
}

impl Walkers {
    fn next(&mut self) -> f32 {
        self.state ^= self.state << 13;
        self.state ^= self.state >> 7;
        self.state ^= self.state << 17;
        (self.state >> 40) as f32 / (1u64 << 24) as f32
    }

    fn new(n: u32) -> Self {
        let mut w = Self {
            state: 0x2011_2011_2011_2011,
            entities: Vec::new(),
        };
        for i in 0..n {
            let position = Vec3::new(w.next() * 76.0 - 38.0, 0.9, w.next() * 76.0 - 38.0);
            let state = EntityState {
                id: EntityId::new(i, 0),
                position,
                rotation: Quat::IDENTITY,
                velocity: Vec3::ZERO,
                animation: 1,
                animation_start: 0,
            };
            w.entities.push((state, Vec3::ZERO));
        }
        w
    }

    fn step(&mut self, tick: u32) {
        let dt = 1.0 / TICK_RATE as f32;
        for k in 0..self.entities.len() {
            let (turn, heading, speed) = (self.next(), self.next(), self.next());
            let (s, target) = &mut self.entities[k];
            if turn < 1.0 / 120.0 || *target == Vec3::ZERO {
                let a = heading * std::f32::consts::TAU;
                *target = Vec3::new(a.cos(), 0.0, a.sin()) * (2.0 + 5.0 * speed);
                let animation = if target.length() > 5.0 { 2 } else { 1 };
                if animation != s.animation {
                    s.animation = animation;
                    s.animation_start = tick;
                }
            }
            s.velocity = s.velocity.lerp(*target, 0.05);
            s.position =
                (s.position + s.velocity * dt).clamp(Vec3::splat(-39.0), Vec3::splat(39.0));
            s.rotation = Quat::from_rotation_y(s.velocity.x.atan2(s.velocity.z));
        }
    }

    fn frame(&self, tick: u32) -> Frame {
        Frame {
            tick,
            entities: self.entities.iter().map(|(s, _)| *s).collect(),
        }
    }
}

fn naive_postcard_bytes(frame: &Frame) -> usize {
    frame
        .entities
        .iter()
        .map(|e| {
            let full = (
                e.id,
                e.position.to_array(),
                e.rotation.to_array(),
                e.velocity.to_array(),
                e.animation,
                e.animation_start,
            );
            // Into a stack buffer, no allocation, as our encoder writes into its reused output.
            let mut buf = [0u8; 128];
            postcard::to_slice(&full, &mut buf)
                .expect("postcard encodes plain data")
                .len()
        })
        .sum()
}

fn main() {
    let cfg = CodecConfig::new(
        Vec3::new(-40.0, -0.5, -40.0),
        Vec3::new(40.0, 11.5, 40.0),
        TICK_RATE,
    );
    let mut walkers = Walkers::new(ENTITIES);
    let mut encoder = SnapshotEncoder::new();
    let mut out = Vec::new();

    // Warm up two seconds so everyone is moving.
    let mut tick = 0;
    for _ in 0..120 {
        tick += 1;
        walkers.step(tick);
    }

    // Steady state: 30 s of 30 Hz snapshots against a baseline three snapshots old.
    let mut sent: Vec<Frame> = Vec::new();
    let (mut delta_bits, mut delta_entities, mut delta_bytes, mut delta_snapshots) = (0, 0, 0, 0);
    let (mut key_bits, mut key_entities, mut naive_bytes, mut naive_entities) = (0, 0, 0, 0);
    let mut deltas: Vec<(Frame, Frame)> = Vec::new();
    for _ in 0..900 {
        for _ in 0..SNAPSHOT_EVERY {
            tick += 1;
            walkers.step(tick);
        }
        let frame = walkers.frame(tick);
        let key = encoder
            .encode(&cfg, &frame, None, 1200, &mut out)
            .expect("encodes");
        key_bits += key.entry_bits;
        key_entities += frame.entities.len();
        naive_bytes += naive_postcard_bytes(&frame);
        naive_entities += frame.entities.len();
        if sent.len() >= ACK_LAG {
            let baseline = &sent[sent.len() - ACK_LAG];
            let stats = encoder
                .encode(&cfg, &frame, Some(baseline), 1200, &mut out)
                .expect("encodes");
            delta_bits += stats.entry_bits;
            delta_bytes += stats.bytes;
            delta_entities += frame.entities.len();
            delta_snapshots += 1;
            if deltas.len() < 64 {
                deltas.push((frame.clone(), baseline.clone()));
            }
        }
        sent.push(frame);
    }
    let key_b = key_bits as f64 / 8.0 / key_entities as f64;
    let delta_b = delta_bits as f64 / 8.0 / delta_entities as f64;
    let naive_b = naive_bytes as f64 / naive_entities as f64;
    println!("RESULT snapshot_keyframe_bytes_per_moving_entity {key_b:.2}");
    println!("RESULT snapshot_delta_bytes_per_moving_entity {delta_b:.2}");
    println!("RESULT naive_postcard_bytes_per_entity {naive_b:.2}");
    println!("RESULT keyframe_vs_naive_ratio {:.3}", key_b / naive_b);
    println!("RESULT delta_vs_naive_ratio {:.3}", delta_b / naive_b);
    println!(
        "RESULT snapshot_delta_bytes_per_snapshot_with_headers_{ENTITIES}_entities {:.1}",
        delta_bytes as f64 / delta_snapshots as f64
    );
    println!(
        "RESULT snapshot_payload_bytes_per_second_{ENTITIES}_moving_30hz {:.0}",
        delta_bytes as f64 / delta_snapshots as f64 * f64::from(TICK_RATE / SNAPSHOT_EVERY)
    );

    // Unchanged: the same frame against itself one tick later.
    let still = walkers.frame(tick);
    let mut later = still.clone();
    later.tick += 1;
    let unchanged = encoder
        .encode(&cfg, &later, Some(&still), 1200, &mut out)
        .expect("encodes");
    println!(
        "RESULT snapshot_unchanged_bytes_per_entity {:.2}",
        unchanged.entry_bits as f64 / 8.0 / f64::from(ENTITIES)
    );

    // Encode cost, the server's way: the world quantised once per snapshot (`prepare`), then
    // 16 clients, each with its own history (acks three snapshots late), every snapshot encoded
    // against each client's acked frame and recorded. The `prepare` time is included. The same
    // 10 s of snapshots are replayed in 7 passes with fresh histories; the fastest pass is the
    // figure (the least disturbed by other work on the machine), the median is printed too.
    let clients = 16;
    let mut recorded: Vec<Frame> = Vec::new();
    for _ in 0..300 {
        for _ in 0..SNAPSHOT_EVERY {
            tick += 1;
            walkers.step(tick);
        }
        recorded.push(walkers.frame(tick));
    }
    let mut passes = Vec::new();
    for _ in 0..7 {
        let mut histories: Vec<SnapshotHistory> =
            (0..clients).map(|_| SnapshotHistory::new(32)).collect();
        let mut encoded = std::time::Duration::ZERO;
        let mut encoded_entities = 0usize;
        for (k, frame) in recorded.iter().enumerate() {
            if k >= ACK_LAG {
                let acked = recorded[k - ACK_LAG].tick;
                for h in &mut histories {
                    h.ack(acked);
                }
            }
            let warm = k >= 30;
            let start = Instant::now();
            encoder.prepare(&cfg, &frame.entities);
            let prepared = start.elapsed();
            for h in &mut histories {
                let copy = frame.clone();
                let start = Instant::now();
                let stats = encoder
                    .encode_recorded(&cfg, copy, h, 1200, &mut out)
                    .expect("encodes");
                let took = start.elapsed();
                black_box(stats);
                if warm {
                    encoded += took;
                    encoded_entities += ENTITIES as usize;
                }
            }
            if warm {
                encoded += prepared;
            }
        }
        passes.push(encoded.as_nanos() as f64 / encoded_entities as f64);
    }
    passes.sort_by(f64::total_cmp);
    let recorded_ns = passes[0];
    println!("RESULT encode_delta_ns_per_entity_per_client {recorded_ns:.1}");
    println!(
        "RESULT encode_delta_ns_per_entity_per_client_median_of_7 {:.1}",
        passes[passes.len() / 2]
    );

    // The same without the history's cached grid (both frames quantised on every call), and
    // keyframes, and naive postcard, over the recorded snapshots.
    let rounds = 200;
    let per = (rounds * deltas.len() * ENTITIES as usize) as f64;
    let start = Instant::now();
    for _ in 0..rounds {
        for (frame, baseline) in &deltas {
            black_box(
                encoder
                    .encode(&cfg, frame, Some(baseline), 1200, &mut out)
                    .expect("encodes"),
            );
        }
    }
    let uncached_ns = start.elapsed().as_nanos() as f64 / per;
    let start = Instant::now();
    for _ in 0..rounds {
        for (frame, _) in &deltas {
            black_box(
                encoder
                    .encode(&cfg, frame, None, 1200, &mut out)
                    .expect("encodes"),
            );
        }
    }
    let key_ns = start.elapsed().as_nanos() as f64 / per;
    let mut naive_passes = Vec::new();
    for _ in 0..7 {
        let start = Instant::now();
        for _ in 0..rounds / 7 {
            for (frame, _) in &deltas {
                black_box(naive_postcard_bytes(frame));
            }
        }
        naive_passes
            .push(start.elapsed().as_nanos() as f64 / (per / rounds as f64 * (rounds / 7) as f64));
    }
    naive_passes.sort_by(f64::total_cmp);
    let naive_ns = naive_passes[0];
    println!("RESULT encode_delta_uncached_ns_per_entity_per_client {uncached_ns:.1}");
    println!("RESULT encode_keyframe_ns_per_entity_per_client {key_ns:.1}");
    println!("RESULT naive_postcard_ns_per_entity {naive_ns:.1}");
    println!(
        "RESULT encode_delta_vs_naive_postcard_time_ratio {:.2}",
        recorded_ns / naive_ns
    );
}
