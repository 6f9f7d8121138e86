//! The server's checkpoint reader: bytes as a checkpoint file → `checkpoint::verify` (magic,
//! format version, lengths, SHA-256, map digest) → for a checkpoint of the default arena, its
//! payload into a world of the arena (`World::restore_state`, as `--resume` does). An input
//! whose first byte is odd is a payload instead: it is wrapped in a valid checkpoint of the
//! arena first (the hash a mutation breaks is made right), so the state decoder is fuzzed
//! past the checksum. Asserted: no panic; a verified payload is exactly the bytes after the
//! header; a refusal is an error value with a reason.

use std::sync::OnceLock;

use engine_content::{MapData, default_map};
use engine_server::ops::checkpoint::{HEADER_BYTES as HEADER, encode, verify};
use engine_sim::world::{World, WorldConfig};

fn map() -> &'static MapData {
    static MAP: OnceLock<MapData> = OnceLock::new();
    MAP.get_or_init(default_map)
}

thread_local! {
    static WORLD: std::cell::RefCell<Option<World>> = const { std::cell::RefCell::new(None) };
}

pub fn run(data: &[u8]) {
    match data.split_first() {
        Some((mode, payload)) if mode % 2 == 1 => check(&wrap(payload)),
        _ => check(data),
    }
}

/// `payload` as the server's store would write it for the arena at tick 1.
fn wrap(payload: &[u8]) -> Vec<u8> {
    encode(1, &map().digest_hex(), payload).expect("the arena's digest is hex")
}

fn check(data: &[u8]) {
    let (_tick, digest, payload) = match verify(data) {
        Ok(v) => v,
        Err(reason) => {
            assert!(!reason.is_empty(), "a refusal without a reason");
            return;
        }
    };
    assert_eq!(
        payload,
        &data[HEADER..],
        "the payload is the bytes after the header"
    );
    if digest != map().digest_hex() {
        return;
    }
    WORLD.with_borrow_mut(|w| {
        let world = w.get_or_insert_with(|| {
            World::new(map(), WorldConfig::default()).expect("the default map loads")
        });
        // A payload that does not decode is an error; one that does replaces the state.
        let _ = world.restore_state(&payload);
    });
}
