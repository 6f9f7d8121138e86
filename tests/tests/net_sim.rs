//! Sessions and replication over the deterministic in-memory network (virtual clock, simulated
//! latency / jitter / loss / reordering, no sockets, no sleeps): joining and seeing the map,
//! inputs moving the player, interpolation tracking the server's trajectory, a lossy jittery
//! link losing no input and showing no jumps, admission (server full, version mismatch),
//! timeouts, despawns and the byte budget.

#[path = "common/netsim.rs"]
mod netsim;

use std::collections::BTreeMap;
use std::time::Duration;

use engine_client::net::{ClientEvent, SessionConfig};
use engine_protocol::EntityId;
use engine_protocol::messages::{
    ClientCommand, DespawnReason, DisconnectReason, EntityKind, INPUT_REDUNDANCY, PROTOCOL_VERSION,
    Phase,
};
use engine_protocol::snapshot::quant::POSITION_STEP;
use engine_server::net::host::{Host, HostConfig};
use engine_server::replication::ReplicationConfig;
use engine_sim::world::WorldConfig;
use glam::Vec3;
use netsim::{LinkConfig, Net};

fn host(config: HostConfig, soldiers: bool) -> Host {
    let map = engine_content::default_map();
    let world = WorldConfig {
        soldiers,
        ..WorldConfig::default()
    };
    Host::new(&map, world, config).expect("default map loads")
}

fn session(name: &str) -> SessionConfig {
    SessionConfig {
        name: name.into(),
        ..SessionConfig::default()
    }
}

fn s(ms: u64) -> Duration {
    Duration::from_millis(ms)
}

fn events(net: &mut Net, i: usize) -> Vec<ClientEvent> {
    std::iter::from_fn(|| net.clients[i].session.poll_event()).collect()
}

fn forward() -> Vec<ClientCommand> {
    vec![ClientCommand::Move {
        forward: 1.0,
        strafe: 0.0,
        run: false,
    }]
}

#[test]
fn join_and_see_the_maps_entities() {
    let mut net = Net::new(host(HostConfig::default(), true), 1);
    let c = net.connect(
        session("ann"),
        LinkConfig::perfect(20),
        LinkConfig::perfect(20),
    );
    net.run(s(1000), |_, _| {});
    let session = &net.clients[c].session;
    assert_eq!(session.phase(), Phase::InGame);
    let player = session.player().expect("welcomed");
    let kinds: Vec<EntityKind> = session.known().map(|(_, k, _, _)| k).collect();
    let count = |k| kinds.iter().filter(|&&x| x == k).count();
    // The arena has an elevator and soldiers; we see them and our own player.
    assert!(count(EntityKind::Elevator) >= 1, "{kinds:?}");
    assert!(count(EntityKind::Soldier) >= 1, "{kinds:?}");
    assert!(session.known().any(|(id, ..)| id == player));
    // Every known entity that is replicated has been interpolated into view.
    let mut view = Vec::new();
    net.clients[c].session.entities(net.now, &mut view);
    assert!(view.iter().any(|e| e.id == player));
    let server_players = net.host.world().scene().iter().count();
    assert!(server_players > 0);
    let st = net.clients[c].session.stats();
    assert!(
        st.frames_applied >= 25,
        "about 30 frames in a second: {st:?}"
    );
    assert_eq!(st.snapshot_errors, 0, "{st:?}");
    let evs = events(&mut net, c);
    assert!(matches!(evs[0], ClientEvent::Joined(_)));
    // The match state arrives with the join: the default frag limit, our player on the board.
    let m = net.clients[c].session.match_info().expect("match state");
    assert_eq!(m.frag_limit, 20);
    assert!(m.scores.iter().any(|r| r.entity == player));
}

#[test]
fn inputs_move_the_player_on_the_server_and_another_client_sees_it() {
    let mut net = Net::new(host(HostConfig::default(), false), 2);
    let a = net.connect(
        session("mover"),
        LinkConfig::perfect(15),
        LinkConfig::perfect(15),
    );
    let b = net.connect(
        session("watcher"),
        LinkConfig::perfect(25),
        LinkConfig::perfect(25),
    );
    net.run(s(500), |_, _| {});
    let pa = net.clients[a].session.player().unwrap();
    let start = net
        .host
        .world()
        .scene()
        .get(pa)
        .unwrap()
        .physics
        .as_ref()
        .unwrap()
        .position();
    net.clients[a].commands = forward();
    net.run(s(1500), |_, _| {});
    let end = net
        .host
        .world()
        .scene()
        .get(pa)
        .unwrap()
        .physics
        .as_ref()
        .unwrap()
        .position();
    let moved = (end - start).length();
    assert!(moved > 3.0, "walked {moved} m in 1.5 s");
    // B sees A's player where the server had it about one interpolation delay ago.
    net.clients[a].commands = vec![ClientCommand::Move {
        forward: 0.0,
        strafe: 0.0,
        run: false,
    }];
    net.run(s(1000), |_, _| {});
    let seen = net.clients[b]
        .session
        .entity(net.now, pa)
        .expect("B sees A");
    let server = net
        .host
        .world()
        .scene()
        .get(pa)
        .unwrap()
        .physics
        .as_ref()
        .unwrap()
        .position();
    assert!(
        seen.position.distance(server.as_vec3()) < 0.05,
        "B sees {} vs server {}",
        seen.position,
        server
    );
    let b_start = seen.position.distance(start.as_vec3());
    assert!(
        b_start > 3.0,
        "B saw the motion: {b_start} m from the start"
    );
}

/// Server positions of `id` by tick.
fn record(host: &Host, id: EntityId, track: &mut BTreeMap<u64, Vec3>) {
    if let Some(p) = host
        .world()
        .scene()
        .get(id)
        .and_then(|e| e.physics.as_ref())
    {
        track.insert(host.tick(), p.position().as_vec3());
    }
}

fn server_at(track: &BTreeMap<u64, Vec3>, rt: f64) -> Option<Vec3> {
    let lo = rt.floor() as u64;
    let (a, b) = (track.get(&lo)?, track.get(&(lo + 1))?);
    Some(a.lerp(*b, (rt - lo as f64) as f32))
}

/// The largest speed along the recorded trajectory (m/s).
fn max_speed(track: &BTreeMap<u64, Vec3>, rate: f32) -> f32 {
    track
        .values()
        .zip(track.values().skip(1))
        .map(|(a, b)| a.distance(*b) * rate)
        .fold(0.0, f32::max)
}

#[test]
fn interpolation_tracks_the_server_trajectory() {
    let config = HostConfig {
        bots: 1,
        ..HostConfig::default()
    };
    let mut net = Net::new(host(config, false), 3);
    let c = net.connect(
        session("eye"),
        LinkConfig::perfect(30),
        LinkConfig::perfect(30),
    );
    let bot = net.host.world().controlled_by(0).unwrap();
    let mut track = BTreeMap::new();
    net.run(s(1500), |h, _| record(h, bot, &mut track));
    let rate = 60.0;
    let mut errors = Vec::new();
    for _ in 0..4000 {
        net.run(s(1), |h, _| record(h, bot, &mut track));
        let session = &net.clients[c].session;
        let Some(rt) = session.render_tick(net.now) else {
            continue;
        };
        let Some(e) = session.entity(net.now, bot) else {
            continue;
        };
        if e.extrapolating {
            continue;
        }
        if let Some(p) = server_at(&track, rt) {
            errors.push(e.position.distance(p));
        }
    }
    let v = max_speed(&track, rate);
    // Quantisation (half a step per axis) plus one interpolation step (the snapshot interval
    // at the top speed: a linear blend between two samples cannot stray further).
    let bound = POSITION_STEP * 3f32.sqrt() + v / 30.0;
    let worst = errors.iter().copied().fold(0.0, f32::max);
    let mean = errors.iter().sum::<f32>() / errors.len() as f32;
    eprintln!("interpolation error: worst {worst} m, mean {mean} m, bound {bound} m, v {v} m/s");
    assert!(errors.len() > 3000, "{} samples", errors.len());
    assert!(v > 1.0, "the bot moved: {v} m/s");
    assert!(
        worst <= bound,
        "worst {worst} m > bound {bound} m (v {v} m/s)"
    );
    assert!(mean < 0.05, "mean error {mean} m");
}

#[test]
fn lossy_jittery_link_loses_no_input_and_shows_no_jumps() {
    let config = HostConfig {
        bots: 1,
        ..HostConfig::default()
    };
    let mut net = Net::new(host(config, false), 4);
    let link = LinkConfig {
        latency: s(40),
        jitter: s(20),
        loss: 0.05,
        stream_delay: Duration::ZERO,
    };
    let c = net.connect(session("lossy"), link, link);
    let bot = net.host.world().controlled_by(0).unwrap();
    net.clients[c].commands = vec![
        ClientCommand::Move {
            forward: 1.0,
            strafe: 0.3,
            run: true,
        },
        ClientCommand::Look {
            yaw: 0.5,
            pitch: 0.0,
        },
    ];
    let mut track = BTreeMap::new();
    net.run(s(1500), |h, _| record(h, bot, &mut track));
    // Sample the view at 60 frames per second for 8 s.
    let mut positions = Vec::new();
    let mut stale = 0;
    for _ in 0..480 {
        net.run(s(16), |h, _| record(h, bot, &mut track));
        let e = net.clients[c]
            .session
            .entity(net.now, bot)
            .expect("bot in view");
        stale += usize::from(e.stale);
        positions.push(e.position);
    }
    let v = max_speed(&track, 60.0);
    // No frame-to-frame step beyond the top speed over a frame plus one snapshot interval of
    // correction after an extrapolation, plus quantisation.
    let bound = v * (0.016 + 1.0 / 30.0) + 2.0 * POSITION_STEP;
    let worst = positions
        .windows(2)
        .map(|w| w[0].distance(w[1]))
        .fold(0.0, f32::max);
    eprintln!("lossy link: worst frame step {worst} m, bound {bound} m, v {v} m/s");
    assert!(
        worst <= bound,
        "jump of {worst} m > bound {bound} m (v {v})"
    );
    assert_eq!(
        stale, 0,
        "5 % loss never leaves the bot without data for 100 ms"
    );
    let (up, down) = net.lost_datagrams(c);
    assert!(
        up > 10 && down > 10,
        "the link did lose datagrams: {up} up, {down} down"
    );
    // No input lost: every sequence number the client sent (and repeated in the datagrams
    // after it) reached the world exactly once.
    let sent = net.clients[c].session.input_seq();
    net.run(s(17 * INPUT_REDUNDANCY as u64), |_, _| {});
    net.clients[c].sending = false;
    net.run(s(300), |_, _| {});
    let info = net
        .host
        .clients()
        .into_iter()
        .find(|i| i.name == "lossy")
        .unwrap();
    assert!(
        info.input.frames_accepted >= sent as u64,
        "{sent} sent: {:?}",
        info.input
    );
    assert_eq!(info.input.frames_missing, 0, "{:?}", info.input);
    assert_eq!(info.input.rate_limited, 0, "{:?}", info.input);
}

#[test]
fn server_full_is_refused_with_a_reason() {
    let config = HostConfig {
        max_clients: 1,
        ..HostConfig::default()
    };
    let mut net = Net::new(host(config, false), 5);
    let a = net.connect(
        session("first"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    net.run(s(200), |_, _| {});
    let b = net.connect(
        session("second"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    net.run(s(200), |_, _| {});
    assert_eq!(net.clients[a].session.phase(), Phase::InGame);
    let reason = net.clients[b].session.close_reason().cloned();
    assert_eq!(
        reason,
        Some(DisconnectReason::ServerFull { max_clients: 1 })
    );
    assert!(reason.unwrap().to_string().contains("server full"));
    assert_eq!(net.host.stats().refused_full, 1);
    assert_eq!(net.host.players(), 1);
}

#[test]
fn version_mismatch_is_refused_with_both_versions() {
    let mut net = Net::new(host(HostConfig::default(), false), 6);
    let config = SessionConfig {
        version: PROTOCOL_VERSION + 7,
        ..session("future")
    };
    let c = net.connect(config, LinkConfig::perfect(10), LinkConfig::perfect(10));
    net.run(s(200), |_, _| {});
    let reason = net.clients[c]
        .session
        .close_reason()
        .cloned()
        .expect("refused");
    assert_eq!(
        reason,
        DisconnectReason::VersionMismatch {
            server: PROTOCOL_VERSION,
            client: PROTOCOL_VERSION + 7
        }
    );
    let text = reason.to_string();
    assert!(
        text.contains(&format!("version {PROTOCOL_VERSION}"))
            && text.contains(&format!("version {}", PROTOCOL_VERSION + 7)),
        "{text}"
    );
    assert_eq!(net.host.stats().refused_version, 1);
    assert_eq!(net.host.players(), 0);
}

#[test]
fn silent_client_times_out_and_its_player_is_despawned_for_others() {
    let mut net = Net::new(host(HostConfig::default(), false), 7);
    let a = net.connect(
        session("quiet"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    let b = net.connect(
        session("other"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    net.run(s(500), |_, _| {});
    let pa = net.clients[a].session.player().unwrap();
    assert!(net.clients[b].session.known().any(|(id, ..)| id == pa));
    events(&mut net, b);
    net.clients[a].mute = true;
    net.run(s(12_000), |_, _| {});
    assert!(
        net.host.world().scene().get(pa).is_none(),
        "player removed after the timeout"
    );
    let evs = events(&mut net, b);
    assert!(
        evs.iter().any(|e| matches!(e, ClientEvent::Despawned { entity, reason: DespawnReason::Removed, .. } if *entity == pa)),
        "{evs:?}"
    );
    assert!(!net.clients[b].session.known().any(|(id, ..)| id == pa));
    // B, which kept talking, is still in.
    assert_eq!(net.clients[b].session.phase(), Phase::InGame);
}

#[test]
fn clean_disconnect_reasons_on_both_sides() {
    let mut net = Net::new(host(HostConfig::default(), false), 8);
    let a = net.connect(
        session("leaver"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    let b = net.connect(
        session("stayer"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    net.run(s(300), |_, _| {});
    net.clients[a].session.close(DisconnectReason::ClientQuit);
    net.run(s(300), |_, _| {});
    assert_eq!(net.host.players(), 1);
    assert_eq!(net.host.stats().leaves, 1);
    net.host.shutdown(net.now);
    net.run(s(300), |_, _| {});
    assert_eq!(
        net.clients[b].session.close_reason(),
        Some(&DisconnectReason::ServerShutdown)
    );
    let evs = events(&mut net, b);
    assert!(evs.iter().any(|e| matches!(
        e,
        ClientEvent::Closed {
            reason: DisconnectReason::ServerShutdown,
            by_peer: true
        }
    )));
}

#[test]
fn tight_byte_budget_is_respected_and_defers_updates() {
    // A tight budget (4 KiB/s: ~136 bytes per snapshot, 67 of them headers and framing) with
    // 12 bots and the soldiers running around and shooting.
    let budget = 4 * 1024;
    let config = HostConfig {
        bots: 12,
        replication: ReplicationConfig {
            bytes_per_second: budget,
            ..ReplicationConfig::default()
        },
        ..HostConfig::default()
    };
    let mut net = Net::new(host(config, true), 9);
    let c = net.connect(
        session("thin"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    net.run(s(2000), |_, _| {});
    let before = net.host.clients()[0].replication.unwrap();
    net.run(s(5000), |_, _| {});
    let after = net.host.clients()[0].replication.unwrap();
    let bytes = (after.snapshot_bytes + after.message_bytes)
        - (before.snapshot_bytes + before.message_bytes);
    let overhead = (after.datagrams - before.datagrams) * 48;
    let rate = (bytes + overhead) as f64 / 5.0;
    assert!(
        rate <= budget as f64 * 1.05,
        "{rate} B/s over the budget of {budget}"
    );
    assert!(
        after.states_deferred > before.states_deferred,
        "budget forced deferrals: {rate} B/s, {after:?}"
    );
    assert!(net.clients[c].session.stats().snapshot_errors == 0);
    // Everything visible still shows (no entity starved into staleness for long).
    let mut view = Vec::new();
    net.clients[c].session.entities(net.now, &mut view);
    let stale = view.iter().filter(|e| e.stale).count();
    let known = net.clients[c].session.known().count();
    assert!(
        view.len() >= 12,
        "{} entities drawn, {known} known, {after:?}",
        view.len()
    );
    assert!(stale * 4 <= view.len(), "{stale} of {} stale", view.len());
}

#[test]
fn sixty_hertz_snapshots_are_supported() {
    let config = HostConfig {
        replication: ReplicationConfig {
            snapshot_rate: 60,
            ..ReplicationConfig::default()
        },
        ..HostConfig::default()
    };
    let mut net = Net::new(host(config, true), 10);
    let c = net.connect(
        session("fast"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    net.run(s(500), |_, _| {});
    let before = net.clients[c].session.stats().frames_applied;
    net.run(s(2000), |_, _| {});
    let per_s = (net.clients[c].session.stats().frames_applied - before) as f64 / 2.0;
    assert!((58.0..=61.0).contains(&per_s), "{per_s} frames per second");
    assert_eq!(net.clients[c].session.welcome().unwrap().snapshot_rate, 60);
    // Delay: two 60 Hz intervals (33 ms) with no jitter.
    let d = net.clients[c].session.interpolation_delay();
    assert!(d >= s(33) && d <= s(36), "{d:?}");
}

#[test]
fn entities_leave_and_reenter_the_area_of_interest() {
    let mut net = Net::new(host(HostConfig::default(), true), 11);
    let c = net.connect(
        session("walker"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    net.run(s(500), |_, _| {});
    let player = net.clients[c].session.player().unwrap();
    let soldiers: Vec<EntityId> = net.clients[c]
        .session
        .known()
        .filter(|(_, k, ..)| *k == EntityKind::Soldier)
        .map(|(id, ..)| id)
        .collect();
    assert!(!soldiers.is_empty());
    events(&mut net, c);
    let teleport = |net: &mut Net, to: glam::DVec3| {
        let p = net.host.world_mut().scene_mut().get_mut(player).unwrap();
        p.physics
            .as_mut()
            .unwrap()
            .action(engine_sim::physics_socket::PhysicsCommand::Teleport(to));
    };
    // Far outside the arena: the soldiers leave the view, the elevator (always relevant) stays.
    teleport(&mut net, glam::DVec3::new(400.0, 50.0, 400.0));
    net.run(s(200), |_, _| {});
    let evs = events(&mut net, c);
    let left: Vec<EntityId> = evs
        .iter()
        .filter_map(|e| match e {
            ClientEvent::Despawned {
                entity,
                reason: DespawnReason::OutOfView,
                ..
            } => Some(*entity),
            _ => None,
        })
        .collect();
    for s in &soldiers {
        assert!(left.contains(s), "soldier {s} left the view: {evs:?}");
    }
    let session = &net.clients[c].session;
    assert!(session.known().any(|(_, k, ..)| k == EntityKind::Elevator));
    assert!(
        session.known().any(|(id, ..)| id == player),
        "own player always known"
    );
    // Back: they spawn again.
    teleport(&mut net, glam::DVec3::new(0.0, 2.0, 0.0));
    net.run(s(200), |_, _| {});
    let back = events(&mut net, c)
        .iter()
        .filter(|e| {
            matches!(
                e,
                ClientEvent::Spawned {
                    kind: EntityKind::Soldier,
                    ..
                }
            )
        })
        .count();
    assert_eq!(back, soldiers.len());
}

#[test]
fn frames_wait_for_the_spawns_they_name() {
    let mut net = Net::new(host(HostConfig::default(), true), 12);
    // Stream bytes arrive 150 ms after datagrams sent at the same time.
    let down = LinkConfig {
        stream_delay: s(150),
        ..LinkConfig::perfect(20)
    };
    let config = SessionConfig {
        emit_frames: true,
        ..session("patient")
    };
    let c = net.connect(config, LinkConfig::perfect(20), down);
    net.run(s(1000), |_, _| {});
    // A second player joins: its spawn reaches the first client 150 ms after the first
    // snapshots naming it.
    net.connect(
        session("late"),
        LinkConfig::perfect(20),
        LinkConfig::perfect(20),
    );
    net.run(s(1000), |_, _| {});
    let st = net.clients[c].session.stats();
    assert!(
        st.frames_held > 0,
        "frames did arrive before their spawns: {st:?}"
    );
    assert!(st.frames_applied > 20, "{st:?}");
    // In the order the application saw them, every frame names only spawned entities.
    let mut spawned = std::collections::BTreeSet::new();
    let mut frames = 0;
    for e in events(&mut net, c) {
        match e {
            ClientEvent::Spawned { entity, .. } => {
                spawned.insert(entity);
            }
            ClientEvent::Frame(f) => {
                frames += 1;
                for s in &f.entities {
                    assert!(
                        spawned.contains(&s.id),
                        "frame {} names unspawned {}",
                        f.tick,
                        s.id
                    );
                }
            }
            _ => {}
        }
    }
    assert!(frames > 20);
}

#[test]
fn garbage_from_peers_is_counted_and_never_panics() {
    let mut net = Net::new(host(HostConfig::default(), true), 13);
    let good = net.connect(
        session("good"),
        LinkConfig::perfect(5),
        LinkConfig::perfect(5),
    );
    net.run(s(200), |_, _| {});
    let mut rng = netsim::SimRng::new(99);
    let mut bytes = |n: usize| -> Vec<u8> { (0..n).map(|_| (rng.f64() * 256.0) as u8).collect() };
    // Fifty connections that send random stream bytes and datagrams.
    for k in 0..50u64 {
        let conn = 10_000 + k;
        net.host.handle_connect(conn, net.now);
        for _ in 0..20 {
            let n = 1 + (k as usize * 7) % 300;
            let b = bytes(n);
            net.host.handle_datagram(conn, net.now, &b);
            net.host.handle_stream(conn, net.now, &b);
        }
    }
    // And the good client's connection gets random datagrams too.
    let conn = net.clients[good].conn;
    for _ in 0..500 {
        let b = bytes(40);
        net.host.handle_datagram(conn, net.now, &b);
    }
    net.run(s(200), |_, _| {});
    while net.host.poll_transmit().is_some() {}
    assert_eq!(net.host.players(), 1, "garbage never joins");
    let info = net
        .host
        .clients()
        .into_iter()
        .find(|i| i.conn == conn)
        .unwrap();
    assert!(info.session.datagrams_malformed > 400, "{:?}", info.session);
    assert_eq!(net.clients[good].session.phase(), Phase::InGame);
}

#[test]
fn an_unchanged_world_costs_only_snapshot_headers() {
    // No soldiers, no bots, the client stands still: after the first acknowledged keyframe
    // every snapshot is a delta with nothing in it (the elevator may move: allow its entry).
    let mut net = Net::new(host(HostConfig::default(), false), 14);
    let c = net.connect(
        session("still"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    net.run(s(3000), |_, _| {});
    let before = net.host.clients()[0].replication.unwrap();
    net.run(s(2000), |_, _| {});
    let after = net.host.clients()[0].replication.unwrap();
    let snapshots = after.snapshots - before.snapshots;
    let per = (after.snapshot_bytes - before.snapshot_bytes) as f64 / snapshots as f64;
    assert!(snapshots >= 59, "{snapshots}");
    assert_eq!(after.keyframes, 1, "one keyframe, then deltas: {after:?}");
    assert!(
        per <= engine_protocol::snapshot::HEADER_LEN as f64 + 12.0,
        "{per} bytes per snapshot"
    );
    assert_eq!(net.clients[c].session.stats().snapshot_errors, 0);
}

/// A spectator's session: `Spectate` instead of `Hello`.
fn spectator(name: &str) -> SessionConfig {
    SessionConfig {
        name: name.into(),
        spectate: true,
        ..SessionConfig::default()
    }
}

#[test]
fn a_spectator_follows_a_bot_sees_every_bot_and_moves_nothing() {
    let config = HostConfig {
        bots: 8,
        ..HostConfig::default()
    };
    let mut net = Net::new(host(config.clone(), false), 31);
    // The same match with nobody watching, stepped on the same virtual clock.
    let mut twin = Net::new(host(config, false), 31);
    let bots: Vec<EntityId> = (0..8)
        .map(|c| net.host.world().controlled_by(c).unwrap())
        .collect();
    let followed = bots[3];
    let start = net
        .host
        .world()
        .scene()
        .get(followed)
        .and_then(|e| e.physics.as_ref())
        .map(|p| p.position().as_vec3())
        .unwrap();
    let w = net.connect(
        spectator("watcher"),
        LinkConfig::perfect(20),
        LinkConfig::perfect(20),
    );
    // The spectator's loop: the camera on the followed bot (where it was at first, until its
    // state arrives), and, every tick, the commands a player would send — which must move
    // nothing.
    let mut next = Duration::ZERO;
    net.clients[w].driver = Some(netsim::Driver(Box::new(move |now, session| {
        if now < next {
            return;
        }
        next = now + s(16);
        let camera = session
            .entity(now, followed)
            .map_or(start, |e| e.position + Vec3::new(0.0, 2.0, -4.0));
        session.send_camera(camera);
        session.send_input(now, &forward());
    })));
    net.run(s(6000), |_, _| {});
    twin.run(s(6000), |_, _| {});

    let c = &net.clients[w].session;
    assert_eq!(c.phase(), Phase::InGame);
    assert_eq!(c.player(), Some(EntityId::NOBODY));
    assert!(c.stats().cameras > 300, "{:?}", c.stats());
    let known: Vec<EntityId> = c.known().map(|(id, ..)| id).collect();
    for b in &bots {
        assert!(known.contains(b), "the spectator sees bot {b}: {known:?}");
    }
    // It follows: the bot drawn where the server has it (the interpolation delay behind).
    assert!(c.entity(net.now, followed).is_some_and(|e| !e.stale));
    let stats = net.host.stats();
    assert_eq!(stats.spectator_joins, 1);
    assert!(
        stats.spectator_inputs_rejected > 300,
        "its inputs are dropped and counted: {stats:?}"
    );
    assert_eq!(net.host.players(), 0, "a spectator is not a player");
    assert_eq!(net.host.spectators(), 1);
    assert_eq!(
        net.host.world().state_hash(),
        twin.host.world().state_hash(),
        "the watched world is the world nobody watched"
    );
}

#[test]
fn spectators_have_their_own_slots_and_cannot_steer_players_cameras() {
    let config = HostConfig {
        max_clients: 1,
        max_spectators: 1,
        ..HostConfig::default()
    };
    let mut net = Net::new(host(config, false), 32);
    let a = net.connect(
        spectator("one"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    net.run(s(200), |_, _| {});
    let b = net.connect(
        spectator("two"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    // Spectators do not take player slots: a player still joins.
    let p = net.connect(
        session("player"),
        LinkConfig::perfect(10),
        LinkConfig::perfect(10),
    );
    net.run(s(300), |_, _| {});
    assert_eq!(net.clients[a].session.phase(), Phase::InGame);
    assert_eq!(net.clients[p].session.phase(), Phase::InGame);
    let reason = net.clients[b].session.close_reason().cloned();
    assert_eq!(
        reason,
        Some(DisconnectReason::SpectatorsFull { max_spectators: 1 })
    );
    assert!(reason.unwrap().to_string().contains("spectator"));
    assert_eq!(net.host.stats().refused_spectators_full, 1);
    assert_eq!((net.host.players(), net.host.spectators()), (1, 1));
    // A player's camera datagram is dropped and counted; its session never sends one.
    net.clients[p].session.send_camera(Vec3::ZERO);
    assert_eq!(net.clients[p].session.stats().cameras, 0);
    let conn = net.clients[p].conn;
    let d = engine_protocol::messages::ClientDatagram::Camera {
        position: [1.0, 2.0, 3.0],
    };
    let now = net.now;
    net.host.handle_datagram(conn, now, &d.encode().unwrap());
    assert_eq!(net.host.stats().cameras_from_players, 1);
    // A non-finite camera does not verify: counted as malformed by the session, never used.
    let bad = engine_protocol::messages::ClientDatagram::Camera {
        position: [f32::NAN, 0.0, 0.0],
    };
    let sconn = net.clients[a].conn;
    net.host.handle_datagram(sconn, now, &bad.encode().unwrap());
    let info = net
        .host
        .clients()
        .into_iter()
        .find(|c| c.conn == sconn)
        .unwrap();
    assert!(info.spectator);
    assert_eq!(info.session.datagrams_malformed, 1);
}
