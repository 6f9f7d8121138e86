//! Client → server bytes. Each record's bytes go through the pure decoders (`ClientDatagram`
//! decode, `verify` in every phase, re-encoding; the control-stream framing of `ClientMsg`,
//! chunking-independent; `peek_hello_version`), and the records drive the server's sans-I/O
//! `Session` (tag 0 stream bytes, 1 a datagram, 2 time passing), which is accepted as soon as
//! it asks to join. Asserted: no panic; only verified datagrams and valid names reach the host;
//! everything the session writes back decodes as `ServerMsg`.

use std::time::Duration;

use engine_protocol::EntityId;
use engine_protocol::messages::{
    ClientDatagram, ClientMsg, FrameReader, MAX_CLIENT_MESSAGE, MAX_NAME_LEN, MAX_SERVER_MESSAGE,
    PROTOCOL_VERSION, Phase, ServerMsg, Welcome, peek_hello_version,
};
use engine_server::net::session::{Session, SessionConfig, SessionEvent};

use crate::records::{Records, millis};
use crate::stream::decode_checked;

pub const PHASES: [Phase; 3] = [Phase::Handshake, Phase::InGame, Phase::Closing];

/// The pure client → server decoders on one byte string.
pub fn decode_bytes(bytes: &[u8]) {
    if let Ok(d) = ClientDatagram::decode(bytes) {
        for phase in PHASES {
            let _ = d.verify(phase);
        }
        let again = d
            .encode()
            .expect("a decoded datagram re-encodes within the size limit");
        let back = ClientDatagram::decode(&again).expect("a re-encoded datagram decodes");
        assert_eq!(back.encode().ok(), Some(again), "re-encoding is not stable");
    }
    let stream = decode_checked::<ClientMsg>(bytes, MAX_CLIENT_MESSAGE);
    for m in &stream.messages {
        for phase in PHASES {
            let _ = m.verify(phase);
        }
    }
    let _ = peek_hello_version(bytes);
}

/// What the test server answers a join request with.
pub fn welcome() -> Welcome {
    Welcome {
        version: PROTOCOL_VERSION,
        client: 1,
        player: EntityId::new(1, 0),
        tick_rate: 60,
        snapshot_rate: 30,
        tick: 0,
        map: "arena.glb".into(),
        map_digest: "00".into(),
        bounds_min: [-50.0; 3],
        bounds_max: [50.0; 3],
        max_input_rate: 120,
        movement: engine_sim::movement::params(&engine_sim::world::WorldConfig::default()),
    }
}

pub fn run(data: &[u8]) {
    let mut now = Duration::from_secs(1);
    let mut session = Session::new(now, SessionConfig::default());
    let mut written = FrameReader::new(MAX_SERVER_MESSAGE);
    for record in Records::new(data) {
        decode_bytes(record.bytes);
        match record.tag % 3 {
            0 => session.handle_stream(now, record.bytes),
            1 => session.handle_datagram(now, record.bytes),
            _ => {
                now += Duration::from_millis(millis(record.bytes));
                session.handle_timeout(now);
            }
        }
        while let Some(event) = session.poll_event() {
            match event {
                SessionEvent::JoinRequest { name, .. } => {
                    assert!(
                        name.len() <= MAX_NAME_LEN,
                        "over-long name {name:?} reached the host"
                    );
                    assert!(
                        !name.chars().any(char::is_control),
                        "control characters in {name:?}"
                    );
                    session.accept(now, welcome());
                }
                SessionEvent::Datagram(d) => {
                    assert_eq!(d.verify(Phase::InGame), Ok(()), "unverified datagram {d:?}");
                }
                SessionEvent::Closed { .. } => {}
            }
        }
        while let Some(bytes) = session.poll_stream() {
            written.push(&bytes);
            loop {
                match written.next_message::<ServerMsg>() {
                    Ok(Some(_)) => {}
                    Ok(None) => break,
                    Err(e) => panic!("the session wrote an undecodable message: {e}"),
                }
            }
        }
        while session.poll_datagram().is_some() {}
        let _ = session.poll_close();
    }
}
