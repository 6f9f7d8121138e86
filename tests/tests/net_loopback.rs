//! The real thing over loopback QUIC: a dedicated server on an ephemeral port, bots as clients.
//! Connecting shows the map's entities; one bot's inputs move its player on the server and the
//! other bot sees it; the interpolated view tracks the server's trajectory; a leaving player is
//! despawned; a full server and a wrong version are refused with clear reasons; a wrong
//! fingerprint is rejected; a local server's fingerprint is found without being given; a
//! server shutdown is announced and the client reconnects to the restarted server.

#[path = "common/loopback.rs"]
mod loopback;

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use engine_client::bot::{Bot, BotConfig, BotScript};
use engine_client::net::{ConnectError, ConnectionStatus, NetClient, SessionConfig};
use engine_protocol::messages::{
    ClientCommand, DespawnReason, DisconnectReason, EntityKind, Fingerprint, PROTOCOL_VERSION,
};
use engine_protocol::snapshot::quant::POSITION_STEP;
use engine_server::net::host::HostConfig;
use glam::Vec3;
use loopback::{bot, connect_config, eventually, start, start_on, state_dir};

const JOIN: Duration = Duration::from_secs(30);
/// Deadline of a condition wait: generous, as the tests run in parallel on a shared machine;
/// a wait that passes returns as soon as its condition holds.
const WAIT: Duration = Duration::from_secs(30);

fn walk() -> BotScript {
    BotScript::Constant(vec![ClientCommand::Move {
        forward: 1.0,
        strafe: 0.0,
        run: false,
    }])
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn connect_and_see_the_maps_entities() {
    let dir = state_dir("see");
    let server = start(&dir, HostConfig::default(), true);
    let b = bot(&server, "viewer", BotScript::Idle);
    let welcome = b.wait_joined(JOIN).await.expect("joins");
    assert_eq!(welcome.version, PROTOCOL_VERSION);
    assert!(
        eventually(WAIT, || {
            let r = b.record();
            let has = |k| r.spawns.iter().any(|s| s.2 == k);
            has(EntityKind::Elevator) && has(EntityKind::Soldier) && r.frames.len() > 10
        })
        .await,
        "spawns and frames arrive: {:?}",
        b.record().spawns
    );
    // The frames hold the entities the server has, at the server's positions: the latest frame
    // shows the elevator where the server has it, to within the quantisation (about 2 mm; the
    // wait covers a frame still in flight or a ride in progress).
    let elevator = b
        .record()
        .spawns
        .iter()
        .find(|s| s.2 == EntityKind::Elevator)
        .unwrap()
        .1;
    let offset = || {
        let r = b.record();
        let (_, last) = r.frames.last().unwrap();
        let state = last.get(elevator.index).expect("elevator in the frame");
        let host = server.host();
        let on_server = host.world().scene().get(elevator).unwrap();
        state
            .position
            .distance(on_server.physics.as_ref().unwrap().position().as_vec3())
    };
    assert!(
        eventually(WAIT, || offset() < 0.01).await,
        "the elevator is still {} m from the server's",
        offset()
    );
    b.stop().await;
    server.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn inputs_move_the_player_and_the_other_bot_sees_it_interpolated() {
    let dir = state_dir("move");
    let server = Arc::new(start(&dir, HostConfig::default(), false));
    let mover = bot(&server, "mover", BotScript::Idle);
    let mut cfg = BotConfig::new(connect_config(&server, "watcher"), BotScript::Idle);
    cfg.record_view = true;
    let watcher = Bot::start(cfg).expect("bot starts");
    let w = mover.wait_joined(JOIN).await.expect("mover joins");
    watcher.wait_joined(JOIN).await.expect("watcher joins");
    let player = w.player;
    let start_pos = {
        let h = server.host();
        h.world()
            .scene()
            .get(player)
            .unwrap()
            .physics
            .as_ref()
            .unwrap()
            .position()
    };
    // Record the server's trajectory of the mover tick by tick from another thread.
    let track: Arc<Mutex<BTreeMap<u64, Vec3>>> = Arc::default();
    let done = Arc::new(AtomicBool::new(false));
    let recorder = {
        let (server, track, done) = (server.clone(), track.clone(), done.clone());
        std::thread::spawn(move || {
            while !done.load(Ordering::Relaxed) {
                {
                    let h = server.host();
                    if let Some(p) = h
                        .world()
                        .scene()
                        .get(player)
                        .and_then(|e| e.physics.as_ref())
                    {
                        track
                            .lock()
                            .unwrap()
                            .insert(h.tick(), p.position().as_vec3());
                    }
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        })
    };
    mover.set_script(walk());
    tokio::time::sleep(Duration::from_millis(2500)).await;
    mover.set_script(BotScript::Constant(vec![ClientCommand::Move {
        forward: 0.0,
        strafe: 0.0,
        run: false,
    }]));
    tokio::time::sleep(Duration::from_millis(500)).await;
    done.store(true, Ordering::Relaxed);
    recorder.join().unwrap();
    let end_pos = {
        let h = server.host();
        h.world()
            .scene()
            .get(player)
            .unwrap()
            .physics
            .as_ref()
            .unwrap()
            .position()
    };
    let moved = (end_pos - start_pos).length();
    assert!(moved > 3.0, "the mover walked {moved} m on the server");
    let record = watcher.stop().await;
    let seen = record.track(player);
    let first = seen.first().expect("watcher saw the mover").1;
    let last = seen.last().unwrap().1;
    assert!(
        first.distance(last) > 3.0,
        "watcher saw {} m of motion",
        first.distance(last)
    );
    // The interpolated view against the server's trajectory at the render tick.
    let track = track.lock().unwrap().clone();
    let v = track
        .iter()
        .zip(track.iter().skip(1))
        .filter(|((a, _), (b, _))| **b == **a + 1)
        .map(|((_, p), (_, q))| p.distance(*q) * 60.0)
        .fold(0.0, f32::max);
    let bound = POSITION_STEP * 3f32.sqrt() + v / 30.0;
    let mut checked = 0;
    let mut worst = 0.0f32;
    for s in &record.views {
        let Some(e) = s.entities.iter().find(|e| e.id == player) else {
            continue;
        };
        if e.extrapolating {
            continue;
        }
        let lo = s.render_tick.floor() as u64;
        let (Some(a), Some(b)) = (track.get(&lo), track.get(&(lo + 1))) else {
            continue;
        };
        let p = a.lerp(*b, (s.render_tick - lo as f64) as f32);
        worst = worst.max(e.position.distance(p));
        checked += 1;
    }
    eprintln!("loopback view vs server: {checked} samples, worst {worst} m, bound {bound} m");
    assert!(checked > 60, "{checked} view samples compared");
    assert!(
        worst <= bound,
        "worst {worst} m over the bound {bound} m (v {v} m/s)"
    );
    mover.stop().await;
    if let Ok(s) = Arc::try_unwrap(server) {
        s.shutdown();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_leaving_player_is_despawned_for_the_others() {
    let dir = state_dir("despawn");
    let server = start(&dir, HostConfig::default(), false);
    let leaver = bot(&server, "leaver", BotScript::Idle);
    let stayer = bot(&server, "stayer", BotScript::Idle);
    let w = leaver.wait_joined(JOIN).await.unwrap();
    stayer.wait_joined(JOIN).await.unwrap();
    assert!(
        eventually(WAIT, || stayer
            .record()
            .spawns
            .iter()
            .any(|s| s.1 == w.player))
        .await
    );
    let r = leaver.stop().await;
    assert!(
        r.closes
            .iter()
            .any(|(reason, _)| *reason == DisconnectReason::ClientQuit)
    );
    assert!(
        eventually(WAIT, || stayer
            .record()
            .despawns
            .iter()
            .any(|d| d.1 == w.player && d.2 == DespawnReason::Removed))
        .await,
        "despawn arrives: {:?}",
        stayer.record().despawns
    );
    assert!(server.host().world().scene().get(w.player).is_none());
    assert!(server.host().stats().leaves >= 1);
    stayer.stop().await;
    server.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn full_server_refuses_with_a_reason() {
    let dir = state_dir("full");
    let config = HostConfig {
        max_clients: 1,
        ..HostConfig::default()
    };
    let server = start(&dir, config, false);
    let first = bot(&server, "first", BotScript::Idle);
    first.wait_joined(JOIN).await.unwrap();
    let mut cfg = connect_config(&server, "second");
    cfg.reconnect = false;
    let second = NetClient::start(cfg).unwrap();
    let err = second.wait_joined(JOIN).await.unwrap_err();
    match &err {
        ConnectError::Closed { reason, .. } => {
            assert_eq!(*reason, DisconnectReason::ServerFull { max_clients: 1 })
        }
        other => panic!("{other}"),
    }
    assert!(err.to_string().contains("server full (1 players)"), "{err}");
    first.stop().await;
    server.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn version_mismatch_is_refused_with_a_clear_message() {
    let dir = state_dir("version");
    let server = start(&dir, HostConfig::default(), false);
    let mut cfg = connect_config(&server, "old");
    cfg.session = SessionConfig {
        version: PROTOCOL_VERSION + 1,
        ..cfg.session
    };
    let client = NetClient::start(cfg).unwrap();
    let err = client.wait_joined(JOIN).await.unwrap_err();
    let text = err.to_string();
    assert!(
        text.contains("protocol version mismatch")
            && text.contains(&format!("server speaks version {PROTOCOL_VERSION}")),
        "{text}"
    );
    // Not retried: retrying cannot fix it.
    assert!(matches!(client.status(), ConnectionStatus::Closed { .. }));
    assert_eq!(client.connections(), 0);
    server.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn wrong_fingerprint_is_rejected() {
    let dir = state_dir("pin");
    let server = start(&dir, HostConfig::default(), false);
    let mut cfg = connect_config(&server, "mitm");
    cfg.fingerprint = Some(Fingerprint([7; 32]));
    cfg.reconnect = false;
    let client = NetClient::start(cfg).unwrap();
    let err = client.wait_joined(JOIN).await.unwrap_err();
    assert!(err.to_string().contains("fingerprint"), "{err}");
    assert_eq!(
        server.host().stats().connections,
        0,
        "no session for a rejected handshake"
    );
    server.shutdown();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn local_server_fingerprint_is_found_automatically() {
    let dir = state_dir("local");
    let server = start(&dir, HostConfig::default(), false);
    let file = server.rendezvous_file().expect("advertised").clone();
    assert!(
        std::fs::read_to_string(&file)
            .unwrap()
            .contains(&server.fingerprint().to_string())
    );
    let mut cfg = connect_config(&server, "local");
    cfg.fingerprint = None;
    cfg.rendezvous = Some(dir.join("rendezvous"));
    let mut client = NetClient::start(cfg).unwrap();
    client
        .wait_joined(JOIN)
        .await
        .expect("joins with the advertised fingerprint");
    client.close().await;
    server.shutdown();
    assert!(!file.exists(), "the fingerprint file goes with the server");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_then_restart_and_the_client_reconnects() {
    let dir = state_dir("restart");
    let server = start(&dir, HostConfig::default(), false);
    let addr = server.addr();
    let fingerprint = server.fingerprint();
    let b = bot(&server, "persistent", BotScript::Idle);
    b.wait_joined(JOIN).await.unwrap();
    server.shutdown();
    assert!(
        eventually(WAIT, || b
            .client()
            .drops()
            .contains(&DisconnectReason::ServerShutdown))
        .await,
        "the client hears the shutdown: {:?}",
        b.client().drops()
    );
    assert!(
        b.record()
            .closes
            .iter()
            .any(|(r, by_peer)| *r == DisconnectReason::ServerShutdown && *by_peer)
    );
    // Same state directory and port: same identity, so the pinned fingerprint still holds.
    let server = start_on(&dir, addr, HostConfig::default(), false);
    assert_eq!(server.fingerprint(), fingerprint);
    b.client()
        .wait_connections(2, Duration::from_secs(15))
        .await
        .expect("reconnects");
    let frames_before = b.record().frames.len();
    assert!(
        eventually(WAIT, || b.record().frames.len() > frames_before + 10).await,
        "snapshots flow again"
    );
    assert_eq!(b.record().welcomes.len(), 2);
    b.stop().await;
    server.shutdown();
}

#[test]
fn bot_command_line_plays_and_reports() {
    let dir = state_dir("cli");
    let server = start(&dir, HostConfig::default(), false);
    let args = engine_client::bot::BotArgs {
        server: server.addr(),
        fingerprint: Some(server.fingerprint()),
        count: 2,
        seconds: 1.5,
        script: "walk".into(),
        name: "cli".into(),
        seed: 3,
    };
    let lines = engine_client::bot::run_cli(&args).expect("bots run");
    assert_eq!(lines.len(), 2);
    for l in &lines {
        assert!(l.contains("1 joins") && l.contains("client quit"), "{l}");
    }
    assert!(server.host().stats().joins >= 2);
    let bad = engine_client::bot::BotArgs {
        script: "dance".into(),
        ..args
    };
    let err = engine_client::bot::run_cli(&bad).unwrap_err();
    assert!(err.to_string().contains("unknown script"), "{err}");
    server.shutdown();
}
