//! Networking benchmark, sans sockets (the host as the quinn shell drives it):
//! - a server tick with 10 000 moving entities (wandering bot players on a procedural terrain)
//!   and 16 connected clients that send inputs every tick and acknowledge every snapshot,
//!   against the same world with the 16 players but no clients, in the same run: the
//!   networking share of the tick (sessions, input validation, interest, priority, snapshot
//!   encoding; goal ≤ 25 %), judged as the tick's growth over that baseline,
//!   `(tick − baseline) / tick`, with the share timed inside the tick printed beside it; the
//!   entities that moved and those any client was sent are counted, not assumed;
//! - bytes per second per client with 256 visible moving entities at 30 Hz (default budget
//!   64 KiB/s), counting snapshot bytes, world messages and 48 bytes of UDP/QUIC framing per
//!   datagram;
//! - demo recording (issue 17): a demo's bytes per minute of a match of 8 and of 32 bots on the
//!   arena, against the live traffic of one client in the same run; the recorder's CPU per
//!   snapshot tick (the same match with and without it, interleaved); playback CPU per 60 Hz
//!   frame (the client's session and interpolation fed from the demo, no rendering).
//!
//! Prints `RESULT <name> <value>` lines. Run: `cargo bench -p engine-server --bench net`.
#![allow(
    clippy::print_stdout,
    reason = "a bench binary prints its RESULT lines"
)]
#![allow(
    clippy::disallowed_methods,
    reason = "a benchmark times work with the clock"
)]

mod common;

use common::{clear_spots, result, terrain_map};

use std::time::{Duration, Instant};

use engine_content::MapData;
use engine_protocol::EntityId;
use engine_protocol::messages::{
    ClientCommand, ClientDatagram, ClientMsg, InputFrame, InputPacket, MAX_CLIENT_MESSAGE,
    PROTOCOL_VERSION, encode_frame,
};
use engine_protocol::snapshot::{SNAPSHOT_TAG, peek_header};
use engine_server::net::host::{ConnId, FIRST_NET_CLIENT, Host, HostConfig, Transmit};
use engine_server::replication::ReplicationStats;
use engine_sim::physics_socket::Body;
use engine_sim::world::{World, WorldConfig};
use glam::{DVec3, Vec3};

fn teleport(host: &mut Host, client: u32, feet: DVec3) {
    let Some(id) = host.world().controlled_by(client) else {
        return;
    };
    host.world_mut().place_character(id, feet);
}

/// A host whose `bots` wander from `spots`, with the map's bounds widened to the spots.
fn field(map: &MapData, spots: &[DVec3], config: HostConfig) -> Host {
    let world_config = WorldConfig {
        soldiers: false,
        frag_limit: 1_000_000,
        ..WorldConfig::default()
    };
    let world = World::new(map, world_config).expect("terrain world");
    let mut host = Host::with_world(world, map, config);
    for (i, &feet) in spots.iter().enumerate() {
        teleport(&mut host, i as u32, feet);
    }
    let b = &map.bounds;
    host.set_bounds(
        Vec3::from_array(b.min) - Vec3::new(0.0, 20.0, 0.0),
        Vec3::from_array(b.max) + Vec3::new(0.0, 40.0, 0.0),
    );
    host
}

/// An emulated client: joined, sends one input datagram per tick, acks every snapshot.
struct Emulated {
    conn: ConnId,
    seq: u32,
    frames: Vec<InputFrame>,
    to_ack: Vec<u32>,
}

fn hello(name: &str) -> Vec<u8> {
    let mut b = Vec::new();
    let msg = ClientMsg::Hello {
        version: PROTOCOL_VERSION,
        name: name.into(),
    };
    encode_frame(&msg, MAX_CLIENT_MESSAGE, &mut b).expect("hello encodes");
    b
}

fn connect(host: &mut Host, n: usize, now: Duration) -> Vec<Emulated> {
    (0..n)
        .map(|i| {
            let conn = i as ConnId + 1;
            host.handle_connect(conn, now);
            host.handle_stream(conn, now, &hello(&format!("client{i}")));
            Emulated {
                conn,
                seq: 0,
                frames: Vec::new(),
                to_ack: Vec::new(),
            }
        })
        .collect()
}

/// Delivers the host's output to the emulated clients (recording snapshot ticks to ack).
fn drain(host: &mut Host, clients: &mut [Emulated]) {
    while let Some(t) = host.poll_transmit() {
        if let Transmit::Datagram { conn, bytes } = t
            && bytes.first() == Some(&SNAPSHOT_TAG)
            && let Ok(h) = peek_header(&bytes)
            && let Some(c) = clients.iter_mut().find(|c| c.conn == conn)
            && h.part + 1 == h.parts
        {
            c.to_ack.push(h.tick);
        }
    }
}

/// The clients' datagrams for one tick: acks of what arrived, then one input datagram.
fn client_traffic(host: &mut Host, clients: &mut [Emulated], now: Duration, k: usize) {
    for c in clients.iter_mut() {
        for tick in c.to_ack.drain(..) {
            let ack = ClientDatagram::Ack { tick }.encode().expect("ack encodes");
            host.handle_datagram(c.conn, now, &ack);
        }
        c.seq += 1;
        let yaw = (k as f32 * 0.01 + c.conn as f32).sin() * 3.0;
        c.frames.insert(
            0,
            InputFrame {
                commands: vec![
                    ClientCommand::Look { yaw, pitch: 0.0 },
                    ClientCommand::Move {
                        forward: 1.0,
                        strafe: 0.0,
                        run: false,
                    },
                ],
                ..Default::default()
            },
        );
        c.frames.truncate(4);
        let d = ClientDatagram::Input(InputPacket {
            seq: c.seq,
            frames: c.frames.clone(),
        });
        host.handle_datagram(c.conn, now, &d.encode().expect("input encodes"));
    }
}

/// One tick of `host` at `now` with the clients' traffic: (whole tick, networking part). The
/// networking part is the clients' datagrams handled, replication, and the output drained; the
/// rest is the simulation (`Host::simulate`: inputs and `World::step`).
fn tick_once(
    host: &mut Host,
    clients: &mut [Emulated],
    now: Duration,
    k: usize,
) -> (Duration, Duration) {
    let t0 = Instant::now();
    client_traffic(host, clients, now, k);
    let t1 = Instant::now();
    host.simulate(now);
    let t2 = Instant::now();
    host.replicate_if_due(now);
    drain(host, clients);
    let t3 = Instant::now();
    (t3 - t0, (t1 - t0) + (t3 - t2))
}

/// Mean time per tick over `ticks` ticks after `warm`: (whole tick, networking part).
fn run(
    host: &mut Host,
    clients: &mut [Emulated],
    warm: usize,
    ticks: usize,
) -> (Duration, Duration) {
    let dt = Duration::from_secs_f64(1.0 / 60.0);
    let (mut total, mut net) = (Duration::ZERO, Duration::ZERO);
    let start = host.tick() as u32;
    for k in 0..(warm + ticks) {
        let (t, n) = tick_once(host, clients, dt * (start + k as u32 + 1), k);
        if k >= warm {
            total += t;
            net += n;
        }
    }
    let n = ticks.max(1) as u32;
    (total / n, net / n)
}

/// Tick means of a host with clients and of its baseline without them, ticked alternately so
/// both see the same machine (a shared VM's load changes over seconds): (baseline tick, tick,
/// networking part).
fn run_against(
    baseline: &mut Host,
    host: &mut Host,
    clients: &mut [Emulated],
    warm: usize,
    ticks: usize,
) -> (Duration, Duration, Duration) {
    let dt = Duration::from_secs_f64(1.0 / 60.0);
    let (mut base, mut total, mut net) = (Duration::ZERO, Duration::ZERO, Duration::ZERO);
    let start = host.tick() as u32;
    for k in 0..(warm + ticks) {
        let now = dt * (start + k as u32 + 1);
        // Which of the two goes first alternates, so neither always runs on a warm cache.
        let ((b, _), (t, n)) = if k % 2 == 0 {
            let b = tick_once(baseline, &mut [], now, k);
            (b, tick_once(host, clients, now, k))
        } else {
            let t = tick_once(host, clients, now, k);
            (tick_once(baseline, &mut [], now, k), t)
        };
        if k >= warm {
            base += b;
            total += t;
            net += n;
        }
    }
    let n = ticks.max(1) as u32;
    (base / n, total / n, net / n)
}

/// One 10 000-entity run with 16 clients under `bytes_per_second`, against the same world
/// with the same 16 players and no clients: (baseline tick, tick, networking) means, the counts
/// and the summed replication counters.
fn tick_run(
    map: &MapData,
    spots: &[DVec3],
    client_spots: &[DVec3],
    bytes_per_second: u32,
    warm: usize,
    ticks: usize,
) -> (Duration, Duration, Duration, Counts, ReplicationStats) {
    let mut config = HostConfig {
        bots: spots.len() as u32,
        max_clients: 16,
        ..HostConfig::default()
    };
    config.replication.bytes_per_second = bytes_per_second;
    let mut baseline = field(map, spots, config.clone());
    for (i, &s) in client_spots.iter().enumerate() {
        let client = FIRST_NET_CLIENT + i as u32;
        baseline.world_mut().add_player(client);
        teleport(&mut baseline, client, s);
    }
    let mut host = field(map, spots, config);
    let mut clients = connect(&mut host, client_spots.len(), Duration::ZERO);
    for (i, &s) in client_spots.iter().enumerate() {
        teleport(&mut host, FIRST_NET_CLIENT + i as u32, s);
    }
    assert_eq!(host.players(), client_spots.len());
    let before = character_positions(&host);
    let (base, tick, net) = run_against(&mut baseline, &mut host, &mut clients, warm, ticks);
    drop(baseline);
    let after = character_positions(&host);
    let moved = after
        .iter()
        .filter(|(id, p)| before.get(id).is_some_and(|b| b.distance(**p) > 0.01))
        .count();
    let infos = host.clients();
    let sent: std::collections::BTreeSet<EntityId> = infos
        .iter()
        .filter_map(|c| host.view(c.conn))
        .flat_map(|v| v.known().iter().copied())
        .collect();
    let visible = infos
        .iter()
        .map(|c| host.view(c.conn).map_or(0, |v| v.known().len()) as f64)
        .sum::<f64>()
        / infos.len().max(1) as f64;
    let mut sum = ReplicationStats::default();
    for r in infos.iter().filter_map(|c| c.replication) {
        sum.snapshots += r.snapshots;
        sum.snapshots_in_debt += r.snapshots_in_debt;
        sum.fresh_states += r.fresh_states;
        sum.snapshot_bytes += r.snapshot_bytes;
        sum.message_bytes += r.message_bytes;
        sum.events += r.events;
        sum.events_dropped += r.events_dropped;
        sum.spawns += r.spawns;
        sum.encode_errors += r.encode_errors;
    }
    let counts = Counts {
        moved,
        sent_to_any: sent.len(),
        visible,
    };
    (base, tick, net, counts, sum)
}

/// What a run replicated, counted at its end.
struct Counts {
    /// Characters that moved more than 1 cm over the run.
    moved: usize,
    /// Entities at least one client was sent.
    sent_to_any: usize,
    /// Entities each client knows, on average.
    visible: f64,
}

fn character_positions(host: &Host) -> std::collections::BTreeMap<EntityId, DVec3> {
    host.world()
        .scene()
        .iter()
        .filter_map(|e| match e.physics.as_ref().map(|p| &p.body) {
            Some(Body::Character { state, .. }) => Some((e.id, state.position)),
            _ => None,
        })
        .collect()
}

fn tick_share() {
    let map = terrain_map(420);
    let n = 10_000;
    let probe = World::new(&map, WorldConfig::default()).expect("terrain world");
    let spots = clear_spots(&probe, [-205.0, -205.0], [205.0, 205.0], 3.9, n + 64);
    assert!(spots.len() >= n, "only {} clear spots", spots.len());
    let spots = &spots[..n];
    // Clients' players stand among the crowd, spread over the field.
    let client_spots: Vec<DVec3> = (0..16).map(|i| spots[(i * 619 + 97) % n]).collect();
    let (warm, ticks) = (30, 120);

    // The default 64 KiB/s budget, then no budget at all (every snapshot sent with every
    // change: the most networking work the tick can see).
    for (name, budget) in [("budget64k", 64 * 1024), ("unlimited", u32::MAX)] {
        let (t_base, tick, net, counts, sum) =
            tick_run(&map, spots, &client_spots, budget, warm, ticks);
        // The clients' cost is what the tick grew by over the same world without them; the
        // share timed inside the tick (datagrams in, replication, output drained) is printed
        // beside it as a cross-check.
        let share = (tick.as_secs_f64() - t_base.as_secs_f64()) / tick.as_secs_f64();
        let timed_share = net.as_secs_f64() / tick.as_secs_f64();
        let per = |v: u64| v as f64 / 16.0;
        result(
            &format!("tick10k_{name}_no_clients_tick_ms"),
            t_base.as_secs_f64() * 1e3,
        );
        result(
            &format!("tick10k_{name}_moving_entities"),
            counts.moved as f64,
        );
        result(
            &format!("tick10k_{name}_entities_sent_to_any_client"),
            counts.sent_to_any as f64,
        );
        result(
            &format!("tick10k_{name}_visible_per_client"),
            counts.visible,
        );
        result(&format!("tick10k_{name}_tick_ms"), tick.as_secs_f64() * 1e3);
        result(
            &format!("tick10k_{name}_networking_ms"),
            net.as_secs_f64() * 1e3,
        );
        result(&format!("tick10k_{name}_net_share_pct"), share * 100.0);
        result(
            &format!("tick10k_{name}_net_share_timed_pct"),
            timed_share * 100.0,
        );
        result(
            &format!("tick10k_{name}_net_share_goal_ratio"),
            share / 0.25,
        );
        result(
            &format!("tick10k_{name}_snapshots_per_client"),
            per(sum.snapshots),
        );
        result(
            &format!("tick10k_{name}_in_debt_per_client"),
            per(sum.snapshots_in_debt),
        );
        result(
            &format!("tick10k_{name}_fresh_states_per_snapshot"),
            sum.fresh_states as f64 / sum.snapshots.max(1) as f64,
        );
        result(
            &format!("tick10k_{name}_bytes_per_snapshot"),
            sum.snapshot_bytes as f64 / sum.snapshots.max(1) as f64,
        );
        let seconds = (warm + ticks) as f64 / 60.0;
        result(
            &format!("tick10k_{name}_message_bytes_per_client_s"),
            per(sum.message_bytes) / seconds,
        );
        result(
            &format!("tick10k_{name}_events_per_client_s"),
            per(sum.events) / seconds,
        );
        result(
            &format!("tick10k_{name}_cosmetic_events_dropped_per_client_s"),
            per(sum.events_dropped) / seconds,
        );
        result(
            &format!("tick10k_{name}_spawns_per_client"),
            per(sum.spawns),
        );
        result(
            &format!("tick10k_{name}_encode_errors"),
            sum.encode_errors as f64,
        );
    }
}

fn bytes_256() {
    let map = terrain_map(160);
    let probe = World::new(&map, WorldConfig::default()).expect("terrain world");
    // 256 wanderers within 40 m of the centre: all within the 60 m interest radius.
    let spots: Vec<DVec3> = clear_spots(&probe, [-40.0, -40.0], [40.0, 40.0], 3.6, 600)
        .into_iter()
        .filter(|p| p.x.hypot(p.z) < 40.0)
        .take(256)
        .collect();
    assert_eq!(spots.len(), 256, "clear spots near the centre");
    // Interest wide enough that all 256 stay in view while they wander.
    let mut config = HostConfig {
        bots: 256,
        ..HostConfig::default()
    };
    config.replication.interest.enter_radius = 150.0;
    config.replication.interest.leave_radius = 180.0;
    let mut host = field(&map, &spots, config);
    let mut clients = connect(&mut host, 1, Duration::ZERO);
    teleport(&mut host, FIRST_NET_CLIENT, DVec3::new(0.0, 10.0, 0.0));
    // Warm up 2 s (spawns, the first keyframe), then measure 10 s.
    run(&mut host, &mut clients, 120, 0);
    let before = host.clients()[0].replication.expect("in game");
    run(&mut host, &mut clients, 0, 600);
    let after = host.clients()[0].replication.expect("in game");
    let seconds = 10.0;
    let datagrams = (after.datagrams - before.datagrams) as f64;
    let payload = (after.snapshot_bytes - before.snapshot_bytes) as f64
        + (after.message_bytes - before.message_bytes) as f64;
    let wire = payload + datagrams * 48.0;
    let visible = host.view(clients[0].conn).map_or(0, |v| v.known().len());
    result("bytes256_visible_entities", visible as f64);
    result(
        "bytes256_snapshots_per_s",
        (after.snapshots - before.snapshots) as f64 / seconds,
    );
    result(
        "bytes256_snapshot_bytes_per_s",
        (after.snapshot_bytes - before.snapshot_bytes) as f64 / seconds,
    );
    result(
        "bytes256_event_and_spawn_bytes_per_s",
        (after.message_bytes - before.message_bytes) as f64 / seconds,
    );
    result("bytes256_payload_bytes_per_s", payload / seconds);
    result("bytes256_wire_bytes_per_s", wire / seconds);
    result("bytes256_budget_ratio", wire / seconds / (64.0 * 1024.0));
    result(
        "bytes256_bits_per_entity_update",
        (after.snapshot_bytes - before.snapshot_bytes) as f64 * 8.0
            / (after.fresh_states - before.fresh_states).max(1) as f64,
    );
    result(
        "bytes256_states_deferred_per_s",
        (after.states_deferred - before.states_deferred) as f64 / seconds,
    );
}

fn arena_host(bots: u32) -> Host {
    let config = HostConfig {
        bots,
        max_clients: 64,
        ..HostConfig::default()
    };
    Host::new(
        &engine_content::default_map(),
        WorldConfig::default(),
        config,
    )
    .expect("arena")
}

fn demo_bytes() {
    for bots in [8u32, 32] {
        // The recorded match and the same match unrecorded, ticked alternately.
        let mut host = arena_host(bots);
        let mut plain = arena_host(bots);
        let mut clients = connect(&mut host, 1, Duration::ZERO);
        let mut plain_clients = connect(&mut plain, 1, Duration::ZERO);
        run(&mut host, &mut clients, 0, 120);
        run(&mut plain, &mut plain_clients, 0, 120);
        let sink = engine_server::replication::demo::MemorySink::default();
        let bytes = sink.bytes();
        host.start_recording(Box::new(sink), "bench", None, String::new(), 0)
            .expect("recording starts");
        let before = host.clients()[0].replication.expect("in game");
        let dt = Duration::from_secs_f64(1.0 / 60.0);
        let ticks = 3600usize;
        let (mut with, mut without) = (Duration::ZERO, Duration::ZERO);
        let start = host.tick() as u32;
        for k in 0..ticks {
            let now = dt * (start + k as u32 + 1);
            let (a, _) = tick_once(&mut host, &mut clients, now, k);
            let (b, _) = tick_once(&mut plain, &mut plain_clients, now, k);
            with += a;
            without += b;
        }
        let after = host.clients()[0].replication.expect("in game");
        let stats = host.stop_recording().expect("recording").stats;
        let minutes = ticks as f64 / 60.0 / 60.0;
        let live = (after.snapshot_bytes - before.snapshot_bytes) as f64
            + (after.message_bytes - before.message_bytes) as f64
            + (after.datagrams - before.datagrams) as f64 * 48.0;
        let demo = bytes.lock().map(|b| b.len()).unwrap_or(0) as f64;
        let snapshots = stats.records.max(1) as f64;
        result(&format!("demo{bots}_bytes_per_min"), demo / minutes);
        result(
            &format!("demo{bots}_live_client_bytes_per_min"),
            live / minutes,
        );
        result(&format!("demo{bots}_to_live_ratio"), demo / live.max(1.0));
        result(&format!("demo{bots}_keyframes"), stats.keyframes as f64);
        result(
            &format!("demo{bots}_recorder_us_per_snapshot"),
            (with.as_secs_f64() - without.as_secs_f64()) * 1e6 / snapshots,
        );
        // Playback: the whole demo at 60 frames per second.
        let parsed = engine_protocol::demo::Demo::parse(&bytes.lock().expect("bytes"))
            .expect("the demo parses");
        let parse_start = Instant::now();
        let mut player = engine_netclient::demo::DemoPlayer::new(parsed).expect("plays");
        let mut out = Vec::new();
        let mut frames = 0u32;
        while !player.at_end() {
            player.advance(dt);
            player.entities(&mut out);
            frames += 1;
        }
        let per_frame = parse_start.elapsed().as_secs_f64() * 1e6 / f64::from(frames.max(1));
        result(&format!("demo{bots}_playback_us_per_frame"), per_frame);
        result(&format!("demo{bots}_playback_entities"), out.len() as f64);
    }
}

fn main() {
    // `-- bytes`, `-- tick` or `-- demo` runs one part only.
    let only = std::env::args().find(|a| a == "bytes" || a == "tick" || a == "demo");
    if only.as_deref().is_none_or(|o| o == "demo") {
        demo_bytes();
    }
    if only.as_deref().is_none_or(|o| o == "bytes") {
        bytes_256();
    }
    if only.as_deref().is_none_or(|o| o == "tick") {
        tick_share();
    }
}
