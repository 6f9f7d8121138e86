//! The snapshot codec end to end: server-side history and encoder, client-side assembler, with
//! loss, reordering and delayed acks; exactness against the quantised server state; sizes; and
//! hostile datagrams.

use engine_protocol::EntityId;
use engine_protocol::snapshot::{
    CodecConfig, DecodeError, EntityState, Frame, FrameAssembler, HEADER_LEN, SnapshotEncoder,
    SnapshotHistory, peek_header,
};
use glam::{Quat, Vec3};

struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    fn range(&mut self, lo: f32, hi: f32) -> f32 {
        lo + (hi - lo) * self.unit()
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next_u64() % n
    }
}

fn arena_cfg(tick_rate: u32) -> CodecConfig {
    CodecConfig::new(
        Vec3::new(-40.0, -0.5, -40.0),
        Vec3::new(40.0, 11.5, 40.0),
        tick_rate,
    )
}

/// A simulated population: walkers that steer, turn and change animation, some idle ones,
/// spinning props with general rotations, and churn (entities leave, slots are reused with a new
/// generation).
struct Population {
    entities: Vec<(EntityState, Vec3)>, // state, heading target velocity
    next_generation: Vec<u32>,
}

impl Population {
    fn new(rng: &mut Rng, n: u32) -> Self {
        let mut entities = Vec::new();
        for i in 0..n {
            entities.push((Self::spawn(rng, EntityId::new(i * 2, 0), 0), Vec3::ZERO));
        }
        Self {
            entities,
            next_generation: vec![1; (n * 2) as usize],
        }
    }

    fn spawn(rng: &mut Rng, id: EntityId, tick: u32) -> EntityState {
        EntityState {
            id,
            position: Vec3::new(rng.range(-38.0, 38.0), 0.9, rng.range(-38.0, 38.0)),
            rotation: Quat::from_rotation_y(rng.range(0.0, std::f32::consts::TAU)),
            velocity: Vec3::ZERO,
            animation: 0,
            animation_start: tick,
        }
    }

    fn step(&mut self, rng: &mut Rng, tick: u32, dt: f32) {
        for (k, (s, target)) in self.entities.iter_mut().enumerate() {
            match k % 4 {
                0 => {} // idle
                3 => {
                    // A spinning prop (general rotation), drifting up and down.
                    s.rotation =
                        (Quat::from_axis_angle(Vec3::new(1.0, 1.0, 0.3).normalize(), dt * 2.0)
                            * s.rotation)
                            .normalize();
                    s.velocity = Vec3::new(0.0, (tick as f32 * 0.05).sin(), 0.0);
                    s.position += s.velocity * dt;
                }
                _ => {
                    if rng.below(60) == 0 || *target == Vec3::ZERO {
                        let a = rng.range(0.0, std::f32::consts::TAU);
                        *target = Vec3::new(a.cos(), 0.0, a.sin()) * rng.range(2.0, 7.0);
                        s.animation = if target.length() > 5.0 { 2 } else { 1 };
                        s.animation_start = tick;
                    }
                    s.velocity = s.velocity.lerp(*target, 0.1);
                    s.position += s.velocity * dt;
                    s.position = s.position.clamp(Vec3::splat(-39.0), Vec3::splat(39.0));
                    let yaw = s.velocity.x.atan2(s.velocity.z);
                    s.rotation = Quat::from_rotation_y(yaw);
                }
            }
        }
        // Churn: one in ~50 ticks an entity leaves and its slot comes back with a new generation.
        if rng.below(50) == 0 && !self.entities.is_empty() {
            let k = rng.below(self.entities.len() as u64) as usize;
            let index = self.entities[k].0.id.index;
            let generation = self.next_generation[index as usize];
            self.next_generation[index as usize] += 1;
            self.entities[k].0 = Self::spawn(rng, EntityId::new(index, generation), tick);
        }
    }

    fn frame(&self, tick: u32) -> Frame {
        Frame {
            tick,
            entities: self.entities.iter().map(|(s, _)| *s).collect(),
        }
    }
}

fn quantized(cfg: &CodecConfig, frame: &Frame) -> Frame {
    Frame {
        tick: frame.tick,
        entities: frame.entities.iter().map(|e| cfg.quantize(e)).collect(),
    }
}

#[test]
fn keyframe_parts_in_any_order_rebuild_the_quantised_frame() {
    let cfg = arena_cfg(60);
    let mut rng = Rng(1);
    let mut pop = Population::new(&mut rng, 600);
    for t in 1..30 {
        pop.step(&mut rng, t, 1.0 / 60.0);
    }
    let frame = pop.frame(30);
    let mut encoder = SnapshotEncoder::new();
    let mut datagrams = Vec::new();
    let stats = encoder
        .encode(&cfg, &frame, None, 1200, &mut datagrams)
        .unwrap();
    assert!(stats.keyframe);
    assert!(datagrams.len() > 1, "600 entities do not fit one datagram");
    assert_eq!(stats.entries, 600);
    for d in &datagrams {
        assert!(d.len() <= 1200, "datagram of {} bytes", d.len());
    }
    datagrams.reverse();
    let mut client = FrameAssembler::new(32);
    let last = datagrams.len() - 1;
    for (k, d) in datagrams.iter().enumerate() {
        let done = client.push(&cfg, d).unwrap();
        assert_eq!(done.is_some(), k == last);
    }
    assert_eq!(client.latest().unwrap(), &quantized(&cfg, &frame));
}

#[test]
fn unchanged_entities_cost_nothing() {
    let cfg = arena_cfg(60);
    let mut rng = Rng(2);
    let pop = Population::new(&mut rng, 1000);
    let base = quantized(&cfg, &pop.frame(10));
    let mut current = base.clone();
    current.tick = 12;
    // Sub-grid noise is no change either.
    for e in &mut current.entities {
        e.position.x += 1e-4;
    }
    let mut encoder = SnapshotEncoder::new();
    let mut out = Vec::new();
    let stats = encoder
        .encode(&cfg, &current, Some(&base), 1200, &mut out)
        .unwrap();
    assert_eq!(
        (stats.entries, stats.datagrams, stats.bytes),
        (0, 1, HEADER_LEN)
    );
}

#[test]
fn delta_stream_with_loss_reordering_and_late_acks_stays_exact() {
    for (seed, loss, tick_rate, snapshot_every) in [
        (3, 0.0, 60, 2),
        (4, 0.2, 60, 2),
        (5, 0.4, 30, 1),
        (6, 0.1, 60, 1),
    ] {
        let cfg = arena_cfg(tick_rate);
        let mut rng = Rng(seed);
        let mut pop = Population::new(&mut rng, 300);
        let mut history = SnapshotHistory::new(32);
        let mut encoder = SnapshotEncoder::new();
        let mut client = FrameAssembler::new(32);
        let mut in_flight: Vec<(u32, Vec<u8>)> = Vec::new(); // (deliver at tick, datagram)
        let mut acks: Vec<(u32, u32)> = Vec::new(); // (deliver at tick, acked tick)
        let mut out = Vec::new();
        let mut completed = 0;
        let mut keyframes = 0;
        for tick in 1..=600u32 {
            pop.step(&mut rng, tick, 1.0 / tick_rate as f32);
            // Acks arrive at the server.
            acks.retain(|&(at, acked)| {
                if at <= tick {
                    history.ack(acked);
                    false
                } else {
                    true
                }
            });
            if tick % snapshot_every == 0 {
                let frame = pop.frame(tick);
                let stats = encoder
                    .encode(&cfg, &frame, history.baseline(), 1200, &mut out)
                    .unwrap();
                keyframes += usize::from(stats.keyframe);
                history.record(frame);
                for d in out.drain(..) {
                    assert!(d.len() <= 1200);
                    if rng.unit() >= loss {
                        in_flight.push((tick + 1 + rng.below(4) as u32, d));
                    }
                }
            }
            // Datagrams arrive, in a shuffled order within the tick.
            let mut arriving: Vec<Vec<u8>> = Vec::new();
            in_flight.retain(|(at, d)| {
                if *at <= tick {
                    arriving.push(d.clone());
                    false
                } else {
                    true
                }
            });
            for k in (1..arriving.len()).rev() {
                arriving.swap(k, rng.below(k as u64 + 1) as usize);
            }
            for d in arriving {
                match client.push(&cfg, &d) {
                    Ok(Some(frame)) => {
                        completed += 1;
                        let sent = pop_frame_sent(&history, frame.tick);
                        assert_eq!(frame, &quantized(&cfg, &sent), "tick {}", frame.tick);
                        acks.push((tick + 1 + rng.below(3) as u32, frame.tick));
                    }
                    Ok(None) => {}
                    // Late parts of ticks already superseded, or deltas against a baseline
                    // the client never completed: dropped, as a real client does.
                    Err(DecodeError::Stale(_) | DecodeError::UnknownBaseline(_)) => {}
                    Err(e) => panic!("valid datagram rejected: {e}"),
                }
            }
        }
        let expected = 600 / snapshot_every as usize;
        assert!(
            completed as f32 > expected as f32 * (1.0 - loss) * 0.4,
            "seed {seed}: only {completed} of {expected} frames completed"
        );
        assert!(
            keyframes < expected / 4,
            "seed {seed}: {keyframes} keyframes: deltas were not used"
        );
    }
}

/// The frame the server recorded for `tick`.
fn pop_frame_sent(history: &SnapshotHistory, tick: u32) -> Frame {
    history
        .frames()
        .find(|f| f.tick == tick)
        .cloned()
        .expect("frame still recorded")
}

#[test]
fn hostile_datagrams_are_errors_never_panics() {
    let cfg = arena_cfg(60);
    let mut rng = Rng(9);
    let mut pop = Population::new(&mut rng, 200);
    let mut encoder = SnapshotEncoder::new();
    let base = pop.frame(1);
    let mut keyframe = Vec::new();
    encoder
        .encode(&cfg, &base, None, 1200, &mut keyframe)
        .unwrap();
    for t in 2..10 {
        pop.step(&mut rng, t, 1.0 / 60.0);
    }
    let mut delta = Vec::new();
    encoder
        .encode(&cfg, &pop.frame(10), Some(&base), 1200, &mut delta)
        .unwrap();
    let valid: Vec<Vec<u8>> = keyframe.iter().chain(delta.iter()).cloned().collect();

    let mut rejected = 0;
    for case in 0..30_000 {
        let mut client = FrameAssembler::new(8);
        for d in &keyframe {
            client.push(&cfg, d).unwrap();
        }
        let mut d = valid[rng.below(valid.len() as u64) as usize].clone();
        match case % 4 {
            0 => {
                let n = rng.below(d.len() as u64) as usize;
                d.truncate(n);
            }
            1 => {
                for _ in 0..1 + rng.below(4) {
                    let at = rng.below(d.len() as u64) as usize;
                    d[at] ^= 1 << rng.below(8);
                }
            }
            2 => {
                let at = HEADER_LEN + rng.below((d.len() - HEADER_LEN) as u64) as usize;
                for b in &mut d[at..] {
                    *b = rng.next_u64() as u8;
                }
            }
            _ => {
                d = (0..rng.below(1500)).map(|_| rng.next_u64() as u8).collect();
                if !d.is_empty() && rng.below(2) == 0 {
                    d[0] = 0xD5;
                }
            }
        }
        if let Err(e) = client.push(&cfg, &d) {
            rejected += 1;
            assert!(!e.to_string().is_empty());
        }
        // Whatever was accepted is a well-formed frame.
        if let Some(f) = client.latest() {
            assert!(f.is_sorted());
            assert!(
                f.entities
                    .iter()
                    .all(|e| e.position.is_finite() && e.rotation.is_finite())
            );
        }
        let stats = client.stats();
        assert_eq!(stats.datagrams, keyframe.len() as u64 + 1);
    }
    assert!(
        rejected > 20_000,
        "only {rejected} of 30000 corrupted datagrams rejected"
    );
}

#[test]
fn header_checks() {
    assert!(matches!(peek_header(&[]), Err(DecodeError::ShortHeader)));
    assert!(matches!(
        peek_header(&[0x01; 40]),
        Err(DecodeError::WrongTag(0x01))
    ));
    let cfg = arena_cfg(60);
    let mut rng = Rng(10);
    let pop = Population::new(&mut rng, 10);
    let mut out = Vec::new();
    SnapshotEncoder::new()
        .encode(&cfg, &pop.frame(5), None, 1200, &mut out)
        .unwrap();
    let h = peek_header(&out[0]).unwrap();
    assert_eq!(
        (
            h.tick,
            h.baseline_tick,
            h.part,
            h.parts,
            h.first_index,
            h.end_index,
            h.entries
        ),
        (5, None, 0, 1, 0, u32::MAX, 10)
    );
    let mut client = FrameAssembler::new(4);
    assert!(client.push(&cfg, &out[0]).unwrap().is_some());
    assert!(matches!(
        client.push(&cfg, &out[0]),
        Err(DecodeError::Stale(5))
    ));
    // A delta against a baseline the client does not hold.
    let mut later = pop.frame(9);
    later.entities[0].position.x += 1.0;
    let mut fake_base = pop.frame(7);
    fake_base.entities.truncate(3);
    let mut delta = Vec::new();
    SnapshotEncoder::new()
        .encode(&cfg, &later, Some(&fake_base), 1200, &mut delta)
        .unwrap();
    assert!(matches!(
        client.push(&cfg, &delta[0]),
        Err(DecodeError::UnknownBaseline(7))
    ));
    assert_eq!(client.stats().stale, 1);
    assert_eq!(client.stats().unknown_baseline, 1);
}
