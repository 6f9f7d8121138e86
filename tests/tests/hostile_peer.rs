//! Hostile peers against a real in-process server over loopback QUIC. Each test plays one class
//! of abuse with hand-built packets, messages or a raw quinn client, and checks four things: the
//! server is still up, a legitimate bot on the same server still gets snapshots (and moves),
//! the offender was dropped or its message ignored, and a counter of the server says so.
//!
//! Classes: random bytes on the UDP port; truncated, corrupted and abandoned QUIC Initials; a
//! handshake flood from many ports; the per-IP connection cap; wrong ALPN; a client refusing
//! the server's certificate; oversized datagrams; oversized and lying stream frames; unknown
//! messages and wrong versions; duplicated, replayed, far-future and gap-jumping input
//! sequences; inputs at 10× the tick rate; NaN/∞/huge values; acting for another player;
//! more streams than allowed; a client that never reads its stream; a client that vanishes;
//! a ping flood (sustained excess disconnects); ack spam forcing keyframes (bandwidth cap).

#[path = "common/hostile.rs"]
mod hostile;
#[path = "common/loopback.rs"]
mod loopback;

use std::time::{Duration, Instant};

use engine_client::bot::{Bot, BotScript};
use engine_protocol::EntityId;
use engine_protocol::messages::{
    ClientCommand, ClientDatagram, DisconnectReason, Fingerprint, FrameReader, MAX_CLIENT_DATAGRAM,
    MAX_SERVER_MESSAGE, PROTOCOL_VERSION, ServerMsg,
};
use engine_server::net::limits::NetLimits;
use engine_server::net::run::RunningServer;
use hostile::{Peer, Relay, any_cert, connect, endpoint, host, info, input, load, position, run};
use loopback::{bot, eventually, start, state_dir};

const LOCAL: [u8; 4] = [127, 0, 0, 1];
const OTHER: [u8; 4] = [127, 0, 0, 2];
/// The deadline of every condition wait: generous, because these tests share a small machine
/// with others; a wait that succeeds returns as soon as its condition holds.
const T: Duration = Duration::from_secs(30);

/// The server's tick and the entity's position, read under one lock (the same instant).
fn tick_and_position(server: &RunningServer, entity: EntityId) -> (u64, glam::Vec3) {
    let h = server.host();
    let at = h.world().position(entity).expect("the entity has a body");
    (h.tick(), at.as_vec3())
}

fn walk() -> BotScript {
    BotScript::Constant(vec![ClientCommand::Move {
        forward: 1.0,
        strafe: 0.0,
        run: false,
    }])
}

/// A server with a walking legitimate bot that has joined.
async fn with_legit(test: &str, limits: NetLimits) -> (loopback::StateDir, RunningServer, Bot) {
    let dir = state_dir(&format!("hostile-{test}"));
    let server = start(&dir, host(limits), false);
    let b = bot(&server, "legit", walk());
    b.wait_joined(T).await.expect("the legitimate client joins");
    (dir, server, b)
}

/// The legitimate bot is still served: more snapshots arrive and its player is in game.
async fn legit_still_served(server: &RunningServer, b: &Bot) {
    let before = b.record().frames.len();
    assert!(
        eventually(T, || b.record().frames.len() >= before + 10).await,
        "the legitimate client keeps receiving snapshots ({before} → {})",
        b.record().frames.len()
    );
    assert!(
        info(server, "legit").is_some_and(|c| c.player.is_some()),
        "the legitimate client is still in game"
    );
    assert!(!server.is_finished(), "the server is still running");
}

/// Initials the handshake gate answered with something other than a handshake: retried,
/// ignored for a rate, refused for a cap.
fn turned_away(stats: &engine_server::net::endpoint::EndpointStats) -> [u64; 5] {
    [
        load(&stats.handshakes_retried),
        load(&stats.handshakes_ignored_ip_rate),
        load(&stats.handshakes_ignored_rate),
        load(&stats.handshakes_refused),
        load(&stats.handshakes_refused_per_ip),
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn random_bytes_on_the_udp_port_are_ignored() {
    let (_dir, server, b) = with_legit("random", NetLimits::default()).await;
    let stats = server.endpoint_stats();
    let (udp0, conns0) = (
        load(&stats.udp_datagrams_in),
        server.host().stats().connections,
    );
    let turned_away0 = turned_away(stats);
    let failed0 = load(&stats.handshakes_failed);
    let ghost = hostile::initials(1).await.remove(0);
    let sock = std::net::UdpSocket::bind("127.0.0.2:0").unwrap();
    let mut rng = engine_sim::rng::SimRng::new(8);
    let mut sent = 0;
    for i in 0..400 {
        let len = 1 + (rng.f64() * 1400.0) as usize;
        let mut d: Vec<u8> = (0..len).map(|_| (rng.f64() * 256.0) as u8).collect();
        // A quarter look like long-header QUIC packets, to reach the Initial parser.
        if i % 4 == 0 {
            d[0] = 0xc0 | (d[0] & 0x0f);
        }
        sock.send_to(&d, server.addr()).unwrap();
        sent += 1;
        // In bursts of 25, each once the endpoint has read as many datagrams as were sent (the
        // legitimate traffic counts too: this only paces), so that a busy server's socket
        // buffer does not overflow and drop what comes last.
        if sent % 25 == 0 {
            assert!(
                eventually(T, || load(&stats.udp_datagrams_in) >= udp0 + sent).await,
                "the garbage reaches the endpoint: {} of {sent} datagrams",
                load(&stats.udp_datagrams_in) - udp0
            );
        }
    }
    // The marker: a genuine Initial after the garbage, from the same socket, never answered.
    // The endpoint handles datagrams in order and the accept loop new connections in order, so
    // once its handshake has failed, whatever the garbage started has been started, and once
    // no handshake is open any more it has ended too. Sent again every 2 s until then, in
    // case it was lost: a copy that arrives while its handshake runs or its connection drains
    // belongs to that connection and starts nothing.
    let deadline = Instant::now() + T;
    let mut resend = Instant::now();
    while !(load(&stats.handshakes_failed) > failed0 && load(&stats.connections_open) == 1) {
        assert!(
            Instant::now() < deadline,
            "the marker handshake fails: {} failed, {} open",
            load(&stats.handshakes_failed) - failed0,
            load(&stats.connections_open)
        );
        if Instant::now() >= resend {
            sock.send_to(&ghost, server.addr()).unwrap();
            resend += Duration::from_secs(2);
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    assert_eq!(
        load(&stats.handshakes_failed),
        failed0 + 1,
        "no handshake from garbage"
    );
    assert_eq!(
        turned_away(stats),
        turned_away0,
        "no garbage reached the handshake gate"
    );
    assert_eq!(
        server.host().stats().connections,
        conns0,
        "no session from garbage"
    );
    legit_still_served(&server, &b).await;
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn truncated_corrupted_and_abandoned_initials() {
    let (_dir, server, b) = with_legit("initial", NetLimits::default()).await;
    let stats = server.endpoint_stats();
    let (udp0, failed0) = (
        load(&stats.udp_datagrams_in),
        load(&stats.handshakes_failed),
    );
    let conns0 = server.host().stats().connections;
    let turned_away0 = turned_away(stats);
    let initials = hostile::initials(3).await;
    let sock = std::net::UdpSocket::bind("127.0.0.2:0").unwrap();
    let full = &initials[0];
    // Truncated below the 1200-byte minimum: dropped before a handshake is even considered.
    for cut in [1, 20, 100, 600, 1199] {
        sock.send_to(&full[..cut], server.addr()).unwrap();
    }
    // Full-size but truncated inside the packet (zero padded), and with its payload corrupted:
    // quinn only finds out when decrypting, so each costs one admitted (rate-limited) Initial
    // and ends as a failed handshake.
    let mut short = initials[1].clone();
    short.truncate(150);
    short.resize(full.len(), 0);
    sock.send_to(&short, server.addr()).unwrap();
    let mut flipped = initials[2].clone();
    for b in &mut flipped[60..100] {
        *b ^= 0x5a;
    }
    sock.send_to(&flipped, server.addr()).unwrap();
    // A genuine Initial whose sender never answers: the handshake starts and times out.
    let ghost = std::net::UdpSocket::bind("127.0.0.2:0").unwrap();
    ghost.send_to(full, server.addr()).unwrap();
    // The three full-size Initials came after the five short ones: the endpoint reads in order
    // and the accept loop takes new connections in order, so once those three have failed and
    // nothing but the legitimate connection is open, anything a short one started has ended
    // (a failed handshake is counted before it stops being open).
    assert!(
        eventually(T, || load(&stats.handshakes_failed) >= failed0 + 3
            && load(&stats.connections_open) == 1)
        .await,
        "the broken and the abandoned handshakes are counted as failed: {} ({} open)",
        load(&stats.handshakes_failed) - failed0,
        load(&stats.connections_open)
    );
    assert_eq!(
        load(&stats.handshakes_failed),
        failed0 + 3,
        "the five short datagrams started nothing"
    );
    assert_eq!(
        turned_away(stats),
        turned_away0,
        "the short datagrams never reached the handshake gate"
    );
    assert!(load(&stats.udp_datagrams_in) >= udp0 + 8);
    assert_eq!(server.host().stats().connections, conns0);
    legit_still_served(&server, &b).await;
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_handshake_flood_from_many_ports_is_rate_limited_and_a_real_client_still_joins() {
    // Rates low enough that the bounds below hold even if the flood is spread over several
    // seconds by a busy machine (each bucket starts full and holds one second's worth).
    let (ip_rate, global_rate) = (2.0, 6.0);
    let limits = NetLimits {
        max_connections_per_ip: 64,
        handshakes_per_s: global_rate as u32,
        handshakes_per_ip_per_s: ip_rate as u32,
        ..NetLimits::default()
    };
    let (_dir, server, b) = with_legit("flood", limits).await;
    let stats = server.endpoint_stats();
    // 100 quinn clients, each on its own port: 60 on one address, then 40 from 20 other
    // addresses. The per-address bucket stops the first crowd, the global one the second. They
    // give up after two seconds (retransmitting their Initial meanwhile). Over a flood lasting
    // D seconds the first address gets at most 2 + 2·D handshakes and all of them 6 + 6·D: at
    // least 40 ignored for the address while D < 9 s, and at least 5 for the global rate while
    // D < 4 s (without counting the retransmissions, which add many more).
    let flood_start = Instant::now();
    let mut attempts = Vec::new();
    for i in 0..100 {
        let ip = if i < 60 {
            [127, 0, 0, 2]
        } else {
            [127, 0, 1, 1 + (i - 60) / 2]
        };
        let ep = endpoint(ip);
        let cfg = hostile::pinned(&server, hostile::transport());
        let to = server.addr();
        attempts.push(tokio::spawn(async move {
            let c = tokio::time::timeout(Duration::from_secs(2), connect(&ep, to, cfg)).await;
            let connected = matches!(c, Ok(Ok(_)));
            drop(c);
            (ep, i < 60, connected, Instant::now())
        }));
    }
    assert!(
        eventually(T, || {
            load(&stats.handshakes_ignored_ip_rate) >= 40
                && load(&stats.handshakes_ignored_rate) >= 5
        })
        .await,
        "ip-rate {} global {} per-ip cap {} total cap {} failed {} open {} udp {}",
        load(&stats.handshakes_ignored_ip_rate),
        load(&stats.handshakes_ignored_rate),
        load(&stats.handshakes_refused_per_ip),
        load(&stats.handshakes_refused),
        load(&stats.handshakes_failed),
        load(&stats.connections_open),
        load(&stats.udp_datagrams_in),
    );
    assert_eq!(
        load(&stats.handshakes_refused),
        0,
        "the rates, not the connection cap, stopped the flood"
    );
    // Under that load new addresses were asked to prove themselves with a Retry first.
    assert!(
        load(&stats.handshakes_retried) > 0,
        "no address-validation Retry during the flood"
    );
    // A new legitimate client right after the flood joins (its Initial may be ignored once;
    // it retransmits).
    let late = bot(&server, "late", BotScript::Idle);
    late.wait_joined(T)
        .await
        .expect("a legitimate client joins during the flood");
    legit_still_served(&server, &b).await;
    // Whatever the flood's duration, no more of it got through than the rates allow over it.
    let (mut from_one, mut all, mut end) = (0u32, 0u32, flood_start);
    let mut endpoints = Vec::new();
    for a in attempts {
        let (ep, first_crowd, connected, finished) = a.await.expect("the attempt ran");
        from_one += u32::from(first_crowd && connected);
        all += u32::from(connected);
        end = end.max(finished);
        endpoints.push(ep);
    }
    let d = end.duration_since(flood_start).as_secs_f64();
    assert!(
        f64::from(from_one) <= ip_rate * (1.0 + d),
        "{from_one} connections from one address over {d:.1} s"
    );
    assert!(
        f64::from(all) <= global_rate * (1.0 + d),
        "{all} connections of the flood over {d:.1} s"
    );
    drop(endpoints);
    late.stop().await;
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connections_per_ip_are_capped() {
    let limits = NetLimits {
        max_connections_per_ip: 3,
        ..NetLimits::default()
    };
    let (_dir, server, b) = with_legit("per-ip", limits).await;
    let stats = server.endpoint_stats();
    let mut peers = Vec::new();
    for i in 0..3 {
        peers.push(Peer::join(&server, [127, 0, 0, 3], &format!("hoarder{i}")).await);
    }
    let ep = endpoint([127, 0, 0, 3]);
    let err = connect(
        &ep,
        server.addr(),
        hostile::pinned(&server, hostile::transport()),
    )
    .await
    .expect_err("the fourth connection from the address is refused");
    assert!(
        matches!(err, quinn::ConnectionError::ConnectionClosed(_)),
        "{err}"
    );
    assert_eq!(load(&stats.handshakes_refused_per_ip), 1);
    // Another address is not affected, and a freed slot can be used again.
    let (other, _) = Peer::join(&server, OTHER, "neighbour").await;
    let open = load(&stats.connections_open);
    drop(peers.pop());
    assert!(
        eventually(T, || info(&server, "hoarder2").is_none()
            && load(&stats.connections_open) == open - 1)
        .await,
        "the closed connection is gone"
    );
    // The address's slot is given back just after the connection stops counting as open: a
    // refusal in between is retried (until T; a slot never freed fails the test).
    let deadline = Instant::now() + T;
    let conn = loop {
        let cfg = hostile::pinned(&server, hostile::transport());
        match connect(&ep, server.addr(), cfg).await {
            Ok(c) => break c,
            Err(quinn::ConnectionError::ConnectionClosed(_)) if Instant::now() < deadline => {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
            Err(e) => panic!("the freed slot cannot be used: {e}"),
        }
    };
    let (mut send, recv) = conn.open_bi().await.expect("control stream");
    send.write_all(&hello(PROTOCOL_VERSION, "again"))
        .await
        .expect("hello");
    let mut again = Peer {
        endpoint: ep,
        conn,
        send,
        recv,
        reader: FrameReader::new(MAX_SERVER_MESSAGE),
    };
    assert!(
        matches!(again.next_msg(T).await, Some(ServerMsg::Welcome(_))),
        "the freed slot is used again"
    );
    legit_still_served(&server, &b).await;
    drop((other, again, peers));
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wrong_alpn_and_a_client_refusing_our_certificate_fail_the_handshake() {
    let (_dir, server, b) = with_legit("alpn", NetLimits::default()).await;
    let stats = server.endpoint_stats();
    let failed0 = load(&stats.handshakes_failed);
    let ep = endpoint(LOCAL);
    let err = connect(&ep, server.addr(), any_cert(b"h3", hostile::transport()))
        .await
        .expect_err("no common application protocol");
    assert!(
        err.to_string().contains("120") || err.to_string().contains("protocol"),
        "{err}"
    );
    assert!(eventually(T, || load(&stats.handshakes_failed) == failed0 + 1).await);
    // The real client's pinning code, pinned to another certificate: the client refuses ours.
    let wrong =
        engine_client::net::tls::client_config(Fingerprint([7; 32]), hostile::transport()).unwrap();
    let err = connect(&ep, server.addr(), wrong)
        .await
        .expect_err("the client refuses the certificate");
    assert!(
        err.to_string().to_lowercase().contains("certificate"),
        "{err}"
    );
    assert!(eventually(T, || load(&stats.handshakes_failed) == failed0 + 2).await);
    assert_eq!(server.host().players(), 1, "only the legitimate player");
    legit_still_served(&server, &b).await;
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_datagrams_are_dropped_and_counted() {
    let (_dir, server, b) = with_legit("big-dgram", NetLimits::default()).await;
    let stats = server.endpoint_stats();
    let (p, _) = Peer::join(&server, LOCAL, "bloater").await;
    let max = p.conn.max_datagram_size().expect("datagrams enabled");
    assert!(
        max > MAX_CLIENT_DATAGRAM,
        "the path carries more than our limit ({max})"
    );
    let mut sent = 0;
    for len in [MAX_CLIENT_DATAGRAM + 1, 800, max] {
        for _ in 0..10 {
            sent += u64::from(p.raw_datagram(vec![0u8; len]));
        }
    }
    assert_eq!(sent, 30);
    assert!(
        eventually(T, || load(&stats.datagrams_oversized) >= 30).await,
        "oversized: {}",
        load(&stats.datagrams_oversized)
    );
    // A legitimate input after them, on the same connection: once it is counted, anything of
    // the oversized ones that went on to the session would have been counted first.
    p.datagram(&input(1, vec![run()]));
    assert!(
        eventually(T, || info(&server, "bloater").unwrap().input.datagrams == 1).await,
        "the input after the oversized datagrams arrives"
    );
    assert_eq!(load(&stats.datagrams_oversized), 30);
    let c = info(&server, "bloater").unwrap();
    assert_eq!(
        c.session.datagrams_in, 1,
        "only the input reached the session"
    );
    assert_eq!(c.session.datagrams_malformed, 0, "never decoded");
    assert!(
        c.player.is_some(),
        "dropping a datagram is not a reason to disconnect"
    );
    legit_still_served(&server, &b).await;
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn oversized_lying_and_unknown_stream_frames_close_the_connection() {
    let (_dir, server, b) = with_legit("frames", NetLimits::default()).await;
    let violation = 6;
    // A declared length far over the limit (nothing behind it).
    let p = Peer::open(
        &server,
        LOCAL,
        hostile::transport(),
        &100_000u32.to_le_bytes(),
    )
    .await;
    let (code, reason) = p.closed(T).await.expect("closed");
    assert_eq!(code, violation, "{reason}");
    assert!(reason.contains("exceeds the limit"), "{reason}");
    // A length that claims less than the Hello that follows: the rest is garbage framing.
    let mut lie = hello(PROTOCOL_VERSION, "liar");
    lie[0] = 3;
    let p = Peer::open(&server, LOCAL, hostile::transport(), &lie).await;
    let (code, reason) = p.closed(T).await.expect("closed");
    assert_eq!(code, violation, "{reason}");
    // A length that claims more than ever comes: the handshake times out.
    let p = Peer::open(&server, LOCAL, hostile::transport(), &[200, 0, 0, 0, 1, 2]).await;
    let (code, _) = p.closed(T).await.expect("closed");
    assert_eq!(code, u64::from(DisconnectReason::HandshakeTimeout.code()));
    // An unknown message variant.
    let p = Peer::open(&server, LOCAL, hostile::transport(), &[2, 0, 0, 0, 9, 0]).await;
    let (code, reason) = p.closed(T).await.expect("closed");
    assert_eq!(code, violation, "{reason}");
    // A wrong protocol version: refused with both versions.
    let mut p = Peer::open(&server, LOCAL, hostile::transport(), &hello(999, "future")).await;
    assert!(matches!(
        p.next_msg(T).await,
        Some(ServerMsg::Refused {
            reason: DisconnectReason::VersionMismatch {
                server: PROTOCOL_VERSION,
                client: 999
            }
        })
    ));
    assert!(
        eventually(T, || server.host().stats().handshakes_abandoned >= 5).await,
        "{:?}",
        server.host().stats()
    );
    legit_still_served(&server, &b).await;
    assert_eq!(server.host().stats().refused_version, 1);
    assert_eq!(server.host().stats().handshakes_abandoned, 5);
    b.stop().await;
}

fn hello(version: u32, name: &str) -> Vec<u8> {
    hostile::hello(version, name)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_datagrams_and_commands_for_another_player_are_ignored() {
    let (_dir, server, b) = with_legit("unknown", NetLimits::default()).await;
    let (p, _) = Peer::join(&server, LOCAL, "forger").await;
    let (victim, vw) = Peer::join(&server, LOCAL, "victim").await;
    // Unknown datagram kinds, a truncated input, an input with a trailing "entity id".
    for bytes in [vec![9, 1, 2, 3], vec![0, 5], {
        let mut d = input(1, vec![run()]).encode().unwrap();
        d.extend([3, 0]);
        d
    }] {
        assert!(p.raw_datagram(bytes));
    }
    assert!(
        eventually(T, || info(&server, "forger")
            .unwrap()
            .session
            .datagrams_malformed
            == 3)
        .await
    );
    // The protocol has no way to name another entity: the forger's inputs move the forger.
    let victim_at = position(&server, vw.player).unwrap();
    let forger_entity = info(&server, "forger").unwrap().player.unwrap();
    let forger_at = position(&server, forger_entity).unwrap();
    for seq in 1..=60 {
        p.datagram(&input(seq, vec![run()]));
        tokio::time::sleep(Duration::from_millis(16)).await;
    }
    assert!(
        eventually(T, || info(&server, "forger").unwrap().input.datagrams == 60).await,
        "all 60 inputs arrive: {:?}",
        info(&server, "forger").unwrap().input
    );
    // However bunched they arrived, each frame was accepted or rate limited, and the burst
    // allowance (a quarter second at twice the tick rate) takes at least 30.
    let s = info(&server, "forger").unwrap().input;
    assert_eq!(
        s.frames_accepted + s.rate_limited + s.frames_rate_limited,
        60,
        "{s:?}"
    );
    assert!(s.frames_accepted >= 30, "{s:?}");
    // The marker that they were applied: the forger runs (1 m is an eighth of a second).
    assert!(
        eventually(T, || {
            let at = position(&server, forger_entity).unwrap();
            at.is_finite() && (at - forger_at).with_y(0.0).length() > 1.0
        })
        .await,
        "the forger's inputs move the forger: {} → {}",
        forger_at,
        position(&server, forger_entity).unwrap()
    );
    assert!(
        position(&server, vw.player).unwrap().distance(victim_at) < 0.05,
        "the victim did not move"
    );
    assert!(info(&server, "forger").unwrap().player.is_some());
    legit_still_served(&server, &b).await;
    drop(victim);
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn duplicated_replayed_far_future_and_gap_jumping_sequences_apply_at_most_once() {
    let (_dir, server, b) = with_legit("seq", NetLimits::default()).await;
    let (p, _) = Peer::join(&server, LOCAL, "replayer").await;
    let step = |f: f32| {
        vec![ClientCommand::Move {
            forward: f,
            strafe: 0.0,
            run: false,
        }]
    };
    let sends: Vec<ClientDatagram> = vec![
        input(10, vec![step(1.0)]),
        input(10, vec![step(1.0)]),
        input(10, vec![step(1.0)]),
        input(12, vec![step(1.0), step(1.0), step(1.0)]),
        // Gap jump: 988 ahead.
        input(1000, vec![step(1.0)]),
        // Replays of old frames, now far behind the window.
        input(12, vec![step(1.0)]),
        input(11, vec![step(1.0)]),
        // Half the sequence space ahead: "older" by serial arithmetic, stale.
        input(1000 + (1 << 31) + 5, vec![step(1.0)]),
        input(1000, vec![step(1.0)]),
    ];
    for d in &sends {
        p.datagram(d);
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    assert!(
        eventually(T, || info(&server, "replayer").unwrap().input.datagrams
            == 9)
        .await,
        "all nine arrive"
    );
    let s = info(&server, "replayer").unwrap().input;
    assert_eq!(
        s.frames_accepted, 4,
        "10, 12, 11 and 1000, each once: {s:?}"
    );
    assert_eq!(s.frames_duplicate, 4, "{s:?}");
    assert_eq!(s.frames_stale, 3, "{s:?}");
    assert!(s.frames_missing >= 900, "{s:?}");
    // A far-future jump is accepted once and then the client only hurts itself.
    p.datagram(&input(1000 + (1 << 30), vec![step(1.0)]));
    p.datagram(&input(1001, vec![step(1.0)]));
    assert!(
        eventually(T, || info(&server, "replayer").unwrap().input.frames_stale
            == 4)
        .await
    );
    assert_eq!(info(&server, "replayer").unwrap().input.frames_accepted, 5);
    legit_still_served(&server, &b).await;
    b.stop().await;
}

/// Sends `per_tick` input datagrams per 1/60 s for `ticks` ticks, each with 8 new frames
/// (a missed beat is made up at once, so all `per_tick × ticks` go out); the next sequence
/// number to use.
async fn flood_inputs(
    p: &Peer,
    commands: Vec<ClientCommand>,
    mut seq: u32,
    per_tick: u32,
    ticks: u32,
) -> u32 {
    let mut interval = tokio::time::interval(Duration::from_micros(16_667));
    for _ in 0..ticks {
        interval.tick().await;
        for _ in 0..per_tick {
            p.datagram(&input(seq, vec![commands.clone(); 8]));
            seq += 8;
        }
    }
    seq
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn inputs_at_ten_times_the_tick_rate_do_not_move_faster_than_running() {
    let (_dir, server, b) = with_legit("speed", NetLimits::default()).await;
    let (p, w) = Peer::join(&server, LOCAL, "speeder").await;
    let stats = server.endpoint_stats();
    let frames_dropped = |server: &RunningServer| {
        // Datagrams dropped whole (8 frames each) at the endpoint or the input pipeline, and
        // frames dropped singly.
        let c = info(server, "speeder").unwrap().input;
        let whole = load(&stats.datagrams_rate_limited)
            + load(&stats.datagrams_byte_limited)
            + c.rate_limited;
        8 * whole + c.frames_rate_limited
    };
    // Get moving first, then measure over the flood (speed in simulated time: distance over
    // the ticks run, both read at one instant).
    let seq = flood_inputs(&p, run(), 8, 1, 30).await;
    let (t0, x0) = tick_and_position(&server, w.player);
    let dropped0 = frames_dropped(&server);
    flood_inputs(&p, run(), seq, 10, 120).await;
    let (t1, x1) = tick_and_position(&server, w.player);
    let seconds = (t1 - t0) as f32 / 60.0;
    let speed = (x1 - x0).with_y(0.0).length() / seconds;
    let run_speed = 8.0;
    assert!(speed <= run_speed * 1.05, "{speed} m/s over {seconds} s");
    assert!(speed > 1.0, "the player does run ({speed} m/s)");
    // 9600 frames sent; the pipeline takes 120 a second plus a burst of 94, so whatever the
    // flood's duration (up to half a minute), at least half of them are dropped.
    let sent_frames = 8 * 10 * 120;
    assert!(
        eventually(T, || frames_dropped(&server) - dropped0 >= sent_frames / 2).await,
        "excess inputs dropped: {} of {sent_frames} frames ({:?})",
        frames_dropped(&server) - dropped0,
        info(&server, "speeder").unwrap().input
    );
    let c = info(&server, "speeder").unwrap();
    assert!(
        c.player.is_some(),
        "a short flood drops, it does not disconnect"
    );
    legit_still_served(&server, &b).await;
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nan_infinite_and_huge_values_are_dropped_or_clamped() {
    let (_dir, server, b) = with_legit("nan", NetLimits::default()).await;
    let (p, w) = Peer::join(&server, LOCAL, "nan").await;
    let bad = vec![
        ClientCommand::Move {
            forward: f32::NAN,
            strafe: 0.0,
            run: true,
        },
        ClientCommand::Look {
            yaw: f32::INFINITY,
            pitch: f32::NEG_INFINITY,
        },
        ClientCommand::Move {
            forward: 1e30,
            strafe: -1e30,
            run: true,
        },
        ClientCommand::Look {
            yaw: 1e30,
            pitch: 1e30,
        },
    ];
    let (t0, x0) = tick_and_position(&server, w.player);
    for seq in 1..=90 {
        p.datagram(&input(seq, vec![bad.clone()]));
        tokio::time::sleep(Duration::from_millis(16)).await;
    }
    assert!(
        eventually(T, || info(&server, "nan").unwrap().input.datagrams == 90).await,
        "all 90 inputs arrive: {:?}",
        info(&server, "nan").unwrap().input
    );
    // Each frame accepted (at least the burst allowance of 30, however bunched they arrived)
    // had two non-finite commands, dropped, and two huge ones, clamped.
    let s = info(&server, "nan").unwrap().input;
    assert_eq!(
        s.frames_accepted + s.rate_limited + s.frames_rate_limited,
        90,
        "{s:?}"
    );
    assert!(s.frames_accepted >= 30, "{s:?}");
    assert_eq!(s.commands, 4 * s.frames_accepted, "{s:?}");
    assert_eq!(s.commands_non_finite, 2 * s.frames_accepted, "{s:?}");
    assert_eq!(s.commands_clamped, 2 * s.frames_accepted, "{s:?}");
    let (t1, x1) = tick_and_position(&server, w.player);
    assert!(x1.is_finite());
    let seconds = (t1 - t0) as f32 / 60.0;
    assert!((x1 - x0).with_y(0.0).length() / seconds <= 8.0 * 1.05);
    legit_still_served(&server, &b).await;
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn more_streams_than_allowed_cannot_be_opened() {
    let (_dir, server, b) = with_legit("streams", NetLimits::default()).await;
    let (p, _) = Peer::join(&server, LOCAL, "streamer").await;
    // The server grants one bidirectional stream (taken) and no unidirectional ones: quinn
    // cannot even open another (the hostile aioquic peer tries anyway, see hostile_aioquic).
    // Stream credit comes in the handshake's transport parameters and in MAX_STREAMS frames,
    // and opening takes it synchronously when there is some; so, after the client has
    // processed server packets for a while (snapshot datagrams keep arriving), an open that is
    // not ready at its first poll was refused, with no timeout to guess.
    legit_still_served(&server, &b).await;
    for _ in 0..10 {
        tokio::time::timeout(T, p.conn.read_datagram())
            .await
            .expect("snapshots reach the streamer")
            .expect("the connection is up");
    }
    let bi = tokio::time::timeout(Duration::ZERO, p.conn.open_bi()).await;
    assert!(bi.is_err(), "a second bidirectional stream was granted");
    let uni = tokio::time::timeout(Duration::ZERO, p.conn.open_uni()).await;
    assert!(uni.is_err(), "a unidirectional stream was granted");
    assert!(info(&server, "streamer").unwrap().player.is_some());
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_never_reads_its_stream_is_kicked_and_its_connection_closed() {
    let dir = state_dir("hostile-noread");
    let mut config = host(NetLimits::default());
    config.session.max_stream_backlog = 64 * 1024;
    let server = start(&dir, config, false);
    let b = bot(&server, "legit", walk());
    b.wait_joined(T).await.unwrap();
    let stats = server.endpoint_stats();
    let open0 = load(&stats.connections_open);
    // A tiny receive window it never drains: the server's writes back up.
    let mut t = hostile::transport();
    t.stream_receive_window(quinn::VarInt::from_u32(2048));
    let (p, _) = Peer::join_with(&server, LOCAL, "sloth", t).await;
    assert_eq!(load(&stats.connections_open), open0 + 1);
    // Notices go to every player; paced, so the reading bot's backlog drains between batches
    // while the sloth's only grows.
    for i in 0..40 {
        for k in 0..8 {
            let mut h = server.host();
            h.notice(Duration::ZERO, &format!("{:0>500}", i * 8 + k));
        }
        tokio::time::sleep(Duration::from_millis(30)).await;
        if info(&server, "sloth").is_none() {
            break;
        }
    }
    // Kicked, and the connection really closes although its goodbye can never be delivered
    // (the writer is stuck behind the unread bytes; it used to keep the connection open for as
    // long as the client kept it alive).
    let (code, reason) = p.closed(T).await.expect("the server closes the connection");
    assert_eq!(code, 7, "{reason}");
    assert!(reason.contains("does not read"), "{reason}");
    assert!(eventually(T, || info(&server, "sloth").is_none()).await);
    assert!(
        eventually(T, || load(&stats.connections_open) == open0).await,
        "the slot is free: {} open",
        load(&stats.connections_open)
    );
    legit_still_served(&server, &b).await;
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_vanishes_is_freed_by_the_idle_timeout() {
    let dir = state_dir("hostile-vanish");
    let mut config = host(NetLimits::default());
    config.session.idle_timeout = Duration::from_secs(1);
    let server = start(&dir, config, false);
    let b = bot(&server, "legit", walk());
    b.wait_joined(T).await.unwrap();
    let relay = Relay::start(server.addr()).await;
    let mut p = Peer::open_via(
        &server,
        relay.addr,
        LOCAL,
        hostile::transport(),
        &hello(PROTOCOL_VERSION, "ghost"),
    )
    .await;
    assert!(matches!(p.next_msg(T).await, Some(ServerMsg::Welcome(_))));
    assert_eq!(server.host().players(), 2);
    relay
        .silent
        .store(true, std::sync::atomic::Ordering::Relaxed);
    assert!(
        eventually(T, || info(&server, "ghost").is_none()).await,
        "the silent client's slot is freed"
    );
    let departures = server.host().take_departures();
    assert!(
        departures
            .iter()
            .any(|d| d.reason == DisconnectReason::IdleTimeout),
        "{departures:?}"
    );
    assert_eq!(server.host().players(), 1);
    legit_still_served(&server, &b).await;
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_sustained_ping_flood_is_dropped_then_disconnected() {
    let limits = NetLimits {
        client_messages_per_s: 200,
        rate_limit_kick_s: 1,
        ..NetLimits::default()
    };
    let (_dir, server, b) = with_legit("pings", limits).await;
    let stats = server.endpoint_stats();
    let (p, _) = Peer::join(&server, LOCAL, "pinger").await;
    let pings0 = server.host().stats().pings;
    let dropped0 = load(&stats.datagrams_rate_limited);
    let flood_start = Instant::now();
    // 1000 pings a second (a missed beat is made up at once) until the server hangs up.
    let flood = async {
        let mut interval = tokio::time::interval(Duration::from_millis(10));
        for n in 0..3000u32 {
            interval.tick().await;
            if p.conn.close_reason().is_some() {
                break;
            }
            for k in 0..10 {
                p.datagram(&ClientDatagram::Ping {
                    nonce: n * 10 + k,
                    client_time_us: 0,
                });
            }
        }
    };
    let (_, closed) = tokio::join!(flood, p.closed(T));
    let flood_s = flood_start.elapsed().as_secs_f64();
    let (code, reason) = closed.expect("disconnected");
    assert_eq!(code, 6, "{reason}");
    assert!(reason.contains("rate limit"), "{reason}");
    assert_eq!(load(&stats.rate_limit_disconnects), 1);
    // The disconnect comes after a second of drops (so there were some). Once the host has
    // seen the connection end (after all its datagrams), the pings that got through, answered
    // by the host, never came faster than the limit: a full bucket of 200, then 200 a second
    // over the flood's duration, whatever it was (plus the legitimate bot's two a second).
    let dropped = load(&stats.datagrams_rate_limited) - dropped0;
    assert!(dropped > 0, "no ping was dropped before the disconnect");
    assert!(
        eventually(T, || info(&server, "pinger").is_none()).await,
        "the host lets the pinger go"
    );
    let answered = server.host().stats().pings - pings0;
    let total_s = flood_start.elapsed().as_secs_f64();
    let allowed = 200.0 + 200.0 * flood_s + 2.0 * total_s + 2.0;
    assert!(
        answered >= 200 && answered as f64 <= allowed,
        "{answered} pongs over {flood_s:.1} s (200 to {allowed:.0}); {dropped} pings dropped"
    );
    legit_still_served(&server, &b).await;
    b.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ack_spam_forcing_keyframes_stays_within_the_bandwidth_cap() {
    let dir = state_dir("hostile-acks");
    let mut config = host(NetLimits::default());
    config.replication.bytes_per_second = 8 * 1024;
    let server = start(&dir, config, true);
    let b = bot(&server, "legit", walk());
    b.wait_joined(T).await.unwrap();
    let (p, _) = Peer::join(&server, LOCAL, "keyframer").await;
    // Bytes out, replication stats and the tick, read at one instant.
    let out = |server: &RunningServer| {
        let h = server.host();
        let c = h
            .clients()
            .into_iter()
            .find(|c| c.name == "keyframer")
            .unwrap();
        (
            c.session.datagram_bytes_out + c.session.stream_bytes_out,
            c.replication.unwrap(),
            h.tick(),
        )
    };
    // Past the join (its Welcome and first keyframe): half a second of simulated time.
    let joined = server.host().tick();
    assert!(
        eventually(T, || {
            let (_, r, tick) = out(&server);
            r.keyframes > 0 && tick >= joined + 30
        })
        .await,
        "the keyframer is being replicated"
    );
    let (bytes0, r0, t0) = out(&server);
    // Acks for ticks never sent (and ancient ones): no baseline is ever confirmed, so every
    // snapshot must be a keyframe; 300 a second (a missed beat is made up at once).
    let mut rng = engine_sim::rng::SimRng::new(3);
    let mut interval = tokio::time::interval(Duration::from_millis(10));
    let mut sent = 0u64;
    for _ in 0..200 {
        interval.tick().await;
        for _ in 0..3 {
            p.datagram(&ClientDatagram::Ack {
                tick: (rng.f64() * f64::from(u32::MAX)) as u32,
            });
            sent += 1;
        }
    }
    // The rate is judged over at least two seconds of simulated time, however long the spam
    // took, and once (nearly) all of it has been processed.
    assert!(
        eventually(T, || {
            let (_, r, tick) = out(&server);
            r.acks_ignored - r0.acks_ignored >= sent * 5 / 6 && tick >= t0 + 120
        })
        .await,
        "acks ignored: {} of {sent}",
        out(&server).1.acks_ignored - r0.acks_ignored
    );
    let (bytes1, r1, t1) = out(&server);
    let seconds = (t1 - t0) as f64 / 60.0;
    let rate = (bytes1 - bytes0) as f64 / seconds;
    assert!(r1.keyframes > r0.keyframes, "keyframes were forced");
    assert!(
        rate <= 8.0 * 1024.0 * 1.1,
        "{rate:.0} B/s to the spammer over {seconds:.1} s (cap 8192)"
    );
    legit_still_served(&server, &b).await;
    b.stop().await;
}
