//! Demo files (issue 17): bytes as a demo file → `Demo::parse` (signature, format, framed and
//! checksummed header and records, tick order) → `DemoPlayer` (the header's `Welcome`, each
//! record's catalog, stream and datagrams into the client's session, seeks back and forth,
//! playing at speed). An input whose first byte is odd is records instead: each of its
//! `Records` becomes one demo record's payload, framed with its length and checksum behind a
//! valid header of the arena, so the record decoder and the session are fuzzed past the CRC.
//! Asserted: no panic; a damaged demo keeps records in strictly increasing ticks and reports
//! an offset inside the file, at the end of its good bytes; what plays is finite.

use std::time::Duration;

use engine_netclient::demo::DemoPlayer;
use engine_protocol::demo::{Demo, crc32};

use crate::records::Records;

pub fn run(data: &[u8]) {
    match data.split_first() {
        Some((mode, rest)) if mode % 2 == 1 => check(&wrap(rest)),
        _ => check(data),
    }
}

/// A valid header of the arena, then every record of `data` framed as a demo record.
fn wrap(data: &[u8]) -> Vec<u8> {
    let mut bytes = crate::seeds::demo_header();
    for r in Records::new(data) {
        bytes.extend_from_slice(&(r.bytes.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&crc32(r.bytes).to_le_bytes());
        bytes.extend_from_slice(r.bytes);
    }
    bytes
}

fn check(data: &[u8]) {
    let demo = match Demo::parse(data) {
        Ok(d) => d,
        Err(e) => {
            assert!(e.offset().is_some_and(|o| o as usize <= data.len()), "{e}");
            return;
        }
    };
    assert!(demo.good_bytes as usize <= data.len());
    assert!(demo.records.windows(2).all(|w| w[0].tick < w[1].tick));
    if let Some(e) = &demo.damage {
        assert_eq!(e.offset(), Some(demo.good_bytes), "{e}");
    } else {
        assert_eq!(demo.good_bytes as usize, data.len());
    }
    let Ok(mut player) = DemoPlayer::new(demo) else {
        return;
    };
    let (first, last) = player.span();
    let mut out = Vec::new();
    let mid = (f64::from(first) + f64::from(last)) / 2.0;
    for tick in [f64::from(last), f64::from(first), mid, f64::NAN, -1e9, 1e12] {
        player.seek(tick);
        player.entities(&mut out);
        assert!(out.iter().all(|e| e.position.is_finite()));
    }
    player.set_speed(4.0);
    for _ in 0..64 {
        player.advance(Duration::from_millis(50));
        player.entities(&mut out);
        while player.poll_event().is_some() {}
    }
    player.seek_keyframe(false);
    player.seek_keyframe(true);
}

/// [`wrap`] for the seed tests.
pub fn wrap_for_test(data: &[u8]) -> Vec<u8> {
    wrap(data)
}
