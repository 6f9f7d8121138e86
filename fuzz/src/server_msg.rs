//! Server → client bytes (what a hostile or broken server can make a client do). Each record's
//! bytes go through the pure decoders (`ServerDatagram` classification, the snapshot header,
//! `Pong` re-encoding; the control-stream framing of `ServerMsg`, chunking-independent, and
//! `verify` in every phase), and the records drive the client's sans-I/O `ClientSession`
//! (tag 0 stream bytes, 1 a datagram, 2 time passing, 3 the player sending an input).
//! Asserted: no panic; every interpolated entity and every applied frame is finite; everything
//! the client writes back decodes and verifies.

use std::time::Duration;

use engine_netclient::net::{ClientEvent, ClientSession, InterpolatedEntity, SessionConfig};
use engine_protocol::messages::{
    ClientCommand, ClientDatagram, ClientMsg, FrameReader, MAX_CLIENT_MESSAGE, MAX_SERVER_MESSAGE,
    Phase, ServerDatagram, ServerMsg,
};
use engine_protocol::snapshot::{Frame, peek_header};

use crate::client_msg::PHASES;
use crate::records::{Records, millis};
use crate::stream::decode_checked;

/// The pure server → client decoders on one byte string.
pub fn decode_bytes(bytes: &[u8]) {
    match ServerDatagram::decode(bytes) {
        Ok(ServerDatagram::Snapshot(part)) => {
            let _ = peek_header(part);
        }
        Ok(ServerDatagram::Pong(pong)) => {
            let again = pong.encode();
            match ServerDatagram::decode(&again) {
                Ok(ServerDatagram::Pong(back)) => assert_eq!(back, pong, "pong round trip"),
                other => panic!("a re-encoded pong decodes as {other:?}"),
            }
        }
        Ok(ServerDatagram::Own(own)) => {
            // Whatever decodes either verifies or is refused; a verified one round-trips.
            if own.verify().is_ok() {
                let again = own.encode().expect("a decoded own state encodes");
                match ServerDatagram::decode(&again) {
                    Ok(ServerDatagram::Own(back)) => assert_eq!(back, own, "own state round trip"),
                    other => panic!("a re-encoded own state decodes as {other:?}"),
                }
            }
        }
        Err(_) => {}
    }
    let stream = decode_checked::<ServerMsg>(bytes, MAX_SERVER_MESSAGE);
    for m in &stream.messages {
        for phase in PHASES {
            let _ = m.verify(phase);
        }
    }
}

fn assert_frame_finite(frame: &Frame) {
    assert!(frame.is_sorted(), "applied frame is not sorted by index");
    for e in &frame.entities {
        assert!(
            e.position.is_finite() && e.rotation.is_finite() && e.velocity.is_finite(),
            "non-finite entity state in an applied frame: {e:?}"
        );
    }
}

fn assert_entities_finite(entities: &[InterpolatedEntity]) {
    for e in entities {
        assert!(
            e.position.is_finite() && e.rotation.is_finite() && e.velocity.is_finite(),
            "non-finite interpolated entity: {e:?}"
        );
    }
}

pub fn run(data: &[u8]) {
    let mut now = Duration::from_secs(1);
    let config = SessionConfig {
        emit_frames: true,
        ..SessionConfig::default()
    };
    let mut client = ClientSession::new(now, config);
    let mut written = FrameReader::new(MAX_CLIENT_MESSAGE);
    let mut entities = Vec::new();
    for record in Records::new(data) {
        decode_bytes(record.bytes);
        match record.tag % 4 {
            0 => client.handle_stream(now, record.bytes),
            1 => client.handle_datagram(now, record.bytes),
            2 => {
                now += Duration::from_millis(millis(record.bytes));
                client.handle_timeout(now);
            }
            _ => {
                client.send_input(
                    now,
                    &[
                        ClientCommand::Move {
                            forward: 1.0,
                            strafe: 0.0,
                            run: true,
                        },
                        ClientCommand::Jump,
                    ],
                );
            }
        }
        while let Some(event) = client.poll_event() {
            if let ClientEvent::Frame(frame) = event {
                assert_frame_finite(&frame);
            }
        }
        while let Some(bytes) = client.poll_stream() {
            written.push(&bytes);
            loop {
                match written.next_message::<ClientMsg>() {
                    Ok(Some(_)) => {}
                    Ok(None) => break,
                    Err(e) => panic!("the client wrote an undecodable message: {e}"),
                }
            }
        }
        while let Some(bytes) = client.poll_datagram() {
            let d = ClientDatagram::decode(&bytes).expect("the client's datagrams decode");
            assert_eq!(d.verify(Phase::InGame), Ok(()), "the client sent {d:?}");
        }
        let _ = client.poll_close();
        client.entities(now, &mut entities);
        assert_entities_finite(&entities);
        if let Some(frame) = client.latest_frame() {
            assert_frame_finite(frame);
        }
    }
}
