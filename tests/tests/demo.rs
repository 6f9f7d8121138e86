//! Demos (issue 17): a server's recording played back through the client's session and
//! interpolation shows what the server simulated, seeking gives what playing gives, a damaged
//! file keeps its good prefix and names the byte where it breaks, and a failing disk stops
//! the recording, never the server.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use engine_netclient::demo::DemoPlayer;
use engine_netclient::net::interp::InterpolatedEntity;
use engine_protocol::EntityId;
use engine_protocol::demo::{Demo, DemoError};
use engine_protocol::snapshot::quant::POSITION_STEP;
use engine_server::net::host::{Host, HostConfig};
use engine_server::replication::demo::DemoSink;
use engine_server::replication::wire::entity_state;
use engine_sim::world::WorldConfig;
use glam::Vec3;

/// A sink in memory that can be told to fail like a full disk after some writes.
#[derive(Debug, Clone, Default)]
struct MemSink {
    bytes: Arc<Mutex<Vec<u8>>>,
    fail_after: Option<usize>,
    writes: usize,
}

impl DemoSink for MemSink {
    fn write(&mut self, bytes: Vec<u8>) -> Result<(), String> {
        if self.fail_after.is_some_and(|n| self.writes >= n) {
            return Err("No space left on device (test)".into());
        }
        self.writes += 1;
        self.bytes.lock().unwrap().extend_from_slice(&bytes);
        Ok(())
    }
    fn finish(&mut self) -> Result<(), String> {
        Ok(())
    }
}

fn host(bots: u32) -> Host {
    let map = engine_content::default_map();
    let config = HostConfig {
        bots,
        ..HostConfig::default()
    };
    Host::new(&map, WorldConfig::default(), config).unwrap()
}

/// Every replicated entity's position as the server simulated it (not quantised).
fn truth(host: &Host) -> BTreeMap<EntityId, Vec3> {
    let tick = host.tick() as u32;
    host.world()
        .scene()
        .iter()
        .filter(|e| e.kind.descriptor().replicated.is_some())
        .filter_map(|e| {
            let (r, p) = (e.render.as_ref()?, e.physics.as_ref()?);
            Some((e.id, entity_state(e.id, r, p, tick).position))
        })
        .collect()
}

struct Recorded {
    bytes: Vec<u8>,
    /// Ground truth at the chosen snapshot ticks.
    truths: BTreeMap<u32, BTreeMap<EntityId, Vec3>>,
}

/// Runs `seconds` of a match of `bots` bots with a recording on, keeping the truth at
/// `samples` snapshot ticks spread over the run.
fn record(bots: u32, seconds: u32, samples: usize, keyframe_every: u32) -> Recorded {
    let mut h = host(bots);
    let sink = MemSink::default();
    let bytes = sink.bytes.clone();
    h.start_recording(Box::new(sink), "mem", None, "test".into(), keyframe_every)
        .unwrap();
    let ticks = seconds * 60;
    let every = ticks / (samples as u32 + 1);
    let mut truths = BTreeMap::new();
    let mut now = Duration::ZERO;
    for i in 1..=ticks {
        now += Duration::from_micros(16_667);
        h.step(now);
        let tick = h.tick() as u32;
        let snapshot = h.replicator().tick() == tick;
        if snapshot && truths.len() < samples && i >= every * (truths.len() as u32 + 1) {
            truths.insert(tick, truth(&h));
        }
    }
    assert_eq!(truths.len(), samples);
    let stats = h.stop_recording().unwrap().stats;
    let bytes = bytes.lock().unwrap().clone();
    assert_eq!(stats.bytes, bytes.len() as u64);
    Recorded { bytes, truths }
}

fn shown(player: &mut DemoPlayer) -> Vec<InterpolatedEntity> {
    let mut out = Vec::new();
    player.entities(&mut out);
    out
}

fn assert_matches(tick: u32, truth: &BTreeMap<EntityId, Vec3>, shown: &[InterpolatedEntity]) {
    let got: BTreeMap<EntityId, Vec3> = shown.iter().map(|e| (e.id, e.position)).collect();
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        truth.keys().collect::<Vec<_>>(),
        "tick {tick}: the same entities"
    );
    for (id, p) in truth {
        let d = (got[id] - *p).abs().max_element();
        assert!(
            d <= POSITION_STEP * 0.5 + 1e-4,
            "tick {tick}: {id} at {} in playback, {p} on the server ({d} m off)",
            got[id]
        );
    }
}

#[test]
fn a_recorded_match_plays_back_as_the_server_ran_it() {
    let rec = record(8, 60, 10, 0);
    let demo = Demo::parse(&rec.bytes).unwrap();
    assert_eq!(demo.damage, None);
    assert!(demo.keyframes().count() >= 12, "a keyframe every 5 s");
    let mut player = DemoPlayer::new(demo).unwrap();
    // Played forward at 1× through the whole match, stopping at each chosen tick.
    let mut shown_at = BTreeMap::new();
    for (&tick, truth) in &rec.truths {
        while player.tick() + 1e-9 < f64::from(tick) {
            player.advance(Duration::from_millis(5));
            if player.tick() > f64::from(tick) {
                player.seek(f64::from(tick));
            }
        }
        assert_eq!(player.tick(), f64::from(tick));
        let s = shown(&mut player);
        assert_matches(tick, truth, &s);
        assert!(s.iter().all(|e| !e.stale && !e.extrapolating));
        shown_at.insert(tick, s);
    }
    // Seeking (backwards, from a keyframe played forward) shows exactly the same.
    for (&tick, s) in shown_at.iter().rev() {
        player.seek(f64::from(tick));
        assert_eq!(&shown(&mut player), s, "seek to {tick}");
    }
    // Speed and pause.
    player.seek(f64::from(*rec.truths.keys().next().unwrap()));
    let t0 = player.tick();
    player.set_speed(4.0);
    player.advance(Duration::from_secs(1));
    assert_eq!(player.tick(), t0 + 240.0);
    player.set_speed(100.0);
    assert_eq!(player.speed(), 4.0);
    player.set_paused(true);
    player.advance(Duration::from_secs(1));
    assert_eq!(player.tick(), t0 + 240.0);
    // Keyframe steps land on keyframes.
    player.seek_keyframe(true);
    let k = player.tick() as u32;
    assert!(
        player
            .demo()
            .records
            .iter()
            .any(|r| r.keyframe && r.tick == k)
    );
}

#[test]
fn a_damaged_demo_names_the_byte_and_its_good_prefix_plays() {
    let rec = record(4, 12, 4, 120);
    let whole = Demo::parse(&rec.bytes).unwrap();
    let (&last_tick, _) = rec.truths.iter().last().unwrap();
    // Cut in the middle of the record after the last chosen tick's, and flip a byte there.
    let cut_record = whole
        .records
        .iter()
        .position(|r| r.tick > last_tick + 4)
        .unwrap();
    // The byte each record ends at, from the records' own encoding after the header.
    let mut ends = Vec::new();
    let mut body = Vec::new();
    for r in &whole.records {
        engine_protocol::demo::encode_record(r, &mut body).unwrap();
        ends.push(body.len() as u64);
    }
    let header_len = rec.bytes.len() as u64 - body.len() as u64;
    let good = header_len + ends[cut_record - 1];
    let torn = &rec.bytes[..good as usize + 11];
    let d = Demo::parse(torn).unwrap();
    assert_eq!(d.records.len(), cut_record);
    let e = d.damage.clone().unwrap();
    assert!(
        matches!(e, DemoError::Truncated { offset, .. } if offset == good),
        "{e}"
    );
    assert!(e.to_string().contains(&format!("byte {good}")), "{e}");

    let mut corrupt = rec.bytes.clone();
    corrupt[good as usize + 20] ^= 0x55;
    let c = Demo::parse(&corrupt).unwrap();
    assert_eq!(c.records.len(), cut_record);
    assert_eq!(c.damage.as_ref().and_then(DemoError::offset), Some(good));

    for demo in [d, c] {
        let mut player = DemoPlayer::new(demo).unwrap();
        for (&tick, truth) in &rec.truths {
            player.seek(f64::from(tick));
            assert_matches(tick, truth, &shown(&mut player));
        }
    }
    assert!(matches!(
        Demo::parse(&rec.bytes[..30]),
        Err(DemoError::Truncated { offset: 12, .. })
    ));
}

#[test]
fn a_failing_disk_stops_the_recording_not_the_server() {
    let mut h = host(4);
    let sink = MemSink {
        fail_after: Some(40),
        ..MemSink::default()
    };
    let bytes = sink.bytes.clone();
    h.start_recording(Box::new(sink), "full.edemo", None, String::new(), 0)
        .unwrap();
    let mut now = Duration::ZERO;
    for _ in 0..600 {
        now += Duration::from_micros(16_667);
        h.step(now);
    }
    assert_eq!(h.tick(), 600, "the server kept ticking");
    assert!(h.recording().is_none());
    assert_eq!(h.stats().recordings_failed, 1);
    let ended = h.take_ended_recording().unwrap();
    assert!(ended.failure.unwrap().contains("No space left"));
    assert_eq!(
        ended.stats.records, 39,
        "the header and 39 records were written"
    );
    // What reached the disk is a good demo.
    let demo = Demo::parse(&bytes.lock().unwrap()).unwrap();
    assert_eq!(demo.damage, None);
    assert_eq!(demo.records.len(), 39);
    assert!(DemoPlayer::new(demo).is_ok());
    // A new recording can start afterwards.
    h.start_recording(Box::new(MemSink::default()), "b", None, String::new(), 0)
        .unwrap();
    assert!(h.recording().is_some());
}
