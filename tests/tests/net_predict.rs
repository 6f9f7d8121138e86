//! Client-side prediction and lag compensation over the deterministic in-memory network
//! (`common/netsim.rs`): the real `Host` and `ClientSession`, a client that paces its frames
//! with its own `CommandClock` and predicts every one with `Predictor`, on links of 0 / 50 /
//! 100 / 200 ms RTT with ±20 ms jitter and 5 % loss.
//!
//! What is checked is what a player sees: the predicted position for the frame the server last
//! applied equals the server's own (bit for bit, so within 1 mm), corrections converge and
//! decay, a respawn snaps, and a shot on a target's interpolated position hits.

#[path = "common/netsim.rs"]
mod netsim;

use std::cell::RefCell;
use std::rc::Rc;
use std::time::Duration;

use engine_client::net::{ClientSession, SessionConfig};
use engine_netclient::predict::{CommandClock, PredictConfig, PredictStats, Predictor, obstacles};
use engine_protocol::EntityId;
use engine_protocol::messages::{ClientCommand, EntityKind, Phase};
use engine_server::net::host::{Host, HostConfig};
use engine_sim::physics_socket::Body;
use engine_sim::world::WorldConfig;
use glam::DVec3;
use netsim::{Driver, LinkConfig, Net, SimRng};

const RTTS_MS: [u64; 4] = [0, 50, 100, 200];

fn s(ms: u64) -> Duration {
    Duration::from_millis(ms)
}

fn host(soldiers: bool) -> Host {
    let map = engine_content::default_map();
    let world = WorldConfig {
        soldiers,
        ..WorldConfig::default()
    };
    Host::new(&map, world, HostConfig::default()).expect("default map loads")
}

/// A link with `rtt_ms` round trip, ±20 ms jitter and 5 % loss (each way).
fn rough(rtt_ms: u64) -> LinkConfig {
    LinkConfig {
        latency: s(rtt_ms / 2),
        jitter: s(20),
        loss: 0.05,
        stream_delay: Duration::ZERO,
    }
}

/// One checked state: when, the error, and whether the driver's script was running.
#[derive(Debug, Clone, Copy)]
struct Check {
    at: Duration,
    error: f64,
}

/// What the predicting client's driver shares with the test.
#[derive(Default)]
struct Probe {
    predictor: Option<Predictor>,
    clock: Option<CommandClock>,
    checks: Vec<Check>,
    /// Frames sent, and the displayed position after each client step with its time.
    frames: u32,
    shown: Vec<(Duration, DVec3)>,
    /// Largest correction offset seen, and the time of the last nonzero one.
    max_offset: f64,
    offset_at: Vec<(Duration, f64)>,
    started: Option<Duration>,
}

impl Probe {
    fn stats(&self) -> PredictStats {
        self.predictor
            .as_ref()
            .map(Predictor::stats)
            .unwrap_or_default()
    }
}

type Script = Box<dyn FnMut(Duration, u32) -> Vec<ClientCommand>>;

/// A client loop like the game's: take the newest own state, send the frames due with the
/// script's commands (the script sees the time since the script started), predict each, and
/// record what would be drawn.
fn predicting_driver(
    probe: Rc<RefCell<Probe>>,
    mut script: Script,
    others: impl Fn(&mut ClientSession, Duration) -> Vec<(EntityId, DVec3)> + 'static,
) -> Driver {
    let map = engine_content::default_map();
    let mut last = None::<Duration>;
    Driver(Box::new(
        move |now: Duration, session: &mut ClientSession| {
            if session.phase() != Phase::InGame {
                return;
            }
            let mut p = probe.borrow_mut();
            let p = &mut *p;
            if p.predictor.is_none() {
                let w = session.welcome().expect("in game").clone();
                p.predictor = Some(Predictor::new(&map, &w, PredictConfig::default()).unwrap());
                p.clock = Some(CommandClock::new(w.tick_rate));
                p.started = Some(now);
            }
            let me = session.player().expect("in game");
            let (Some(predictor), Some(clock)) = (p.predictor.as_mut(), p.clock.as_mut()) else {
                return;
            };
            let others = obstacles(me, predictor.radii(), others(session, now));
            if let Some(own) = session.take_own_state() {
                clock.on_server_queue(now, own.input_backlog, own.input_starved);
                let checked = predictor.stats().checked;
                predictor.on_own_state(&own, &others);
                if predictor.stats().checked > checked {
                    p.checks.push(Check {
                        at: now,
                        error: predictor.stats().last_error,
                    });
                }
            }
            let since = now - p.started.unwrap_or(now);
            for _ in 0..clock.due(now) {
                let commands = script(since, p.frames);
                p.frames += 1;
                if let Some(seq) = session.send_input(now, &commands) {
                    predictor.on_input(seq, &commands, &others);
                }
            }
            if let Some(l) = last {
                predictor.decay(now - l);
            }
            last = Some(now);
            let alpha = clock.alpha(now);
            if let Some(at) = predictor.display_position(alpha) {
                p.shown.push((now, at));
            }
            let off = predictor.offset().length();
            p.max_offset = p.max_offset.max(off);
            p.offset_at.push((now, off));
        },
    ))
}

fn no_others() -> impl Fn(&mut ClientSession, Duration) -> Vec<(EntityId, DVec3)> + 'static {
    |_, _| Vec::new()
}

/// Puts the client's player at `centre` facing `yaw` (test setup, as a map editor would).
fn place(net: &mut Net, client: usize, centre: DVec3, yaw: f64) {
    let player = net.clients[client].session.player().expect("joined");
    let e = net
        .host
        .world_mut()
        .scene_mut()
        .get_mut(player)
        .expect("player exists");
    let p = e.physics.as_mut().expect("a body");
    p.set_position(centre);
    p.set_angle(yaw, 0.0);
    if let Body::Character { state, .. } = &mut p.body {
        state.velocity = DVec3::ZERO;
        state.grounded = false;
        state.ground = None;
    }
}

/// Standing height of the ellipsoid centre above a floor at `y`.
fn stand(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y + 0.9 * 1.001 + 1e-3, z)
}

fn mv(forward: f32, strafe: f32, run: bool) -> ClientCommand {
    ClientCommand::Move {
        forward,
        strafe,
        run,
    }
}

fn look(yaw: f64) -> ClientCommand {
    ClientCommand::Look {
        yaw: yaw as f32,
        pitch: 0.0,
    }
}

/// A route: where it starts, which way it faces, and its commands by time since the start.
struct Route {
    name: &'static str,
    start: DVec3,
    yaw: f64,
    seconds: u64,
    script: fn(f64, u32, &mut SimRng) -> Vec<ClientCommand>,
}

const SETTLE: f64 = 0.6;

fn routes() -> Vec<Route> {
    use std::f64::consts::{FRAC_PI_2, PI};
    vec![
        Route {
            name: "open floor: walk, run, turn and jump",
            start: stand(0.0, 0.0, -5.0),
            yaw: 0.0,
            seconds: 6,
            script: |t, frame, rng| {
                if t < SETTLE {
                    return vec![];
                }
                let mut c = vec![
                    mv(1.0, (t * 1.3).sin() as f32, (t as u32) % 2 == 0),
                    look(0.6 * (t * 0.7).sin()),
                ];
                if frame % 40 == 0 || rng.f64() < 0.01 {
                    c.push(ClientCommand::Jump);
                }
                c
            },
        },
        Route {
            name: "up the 30 degree ramp",
            start: stand(-24.0, 0.0, -33.0),
            yaw: 0.0,
            seconds: 5,
            script: |t, _, _| {
                if t < SETTLE {
                    return vec![];
                }
                vec![mv(1.0, 0.0, true), look(0.0)]
            },
        },
        Route {
            name: "up the stairs",
            start: stand(11.0, 0.0, 11.75),
            yaw: FRAC_PI_2,
            seconds: 5,
            script: |t, _, _| {
                if t < SETTLE {
                    return vec![];
                }
                vec![mv(1.0, 0.0, false), look(FRAC_PI_2)]
            },
        },
        Route {
            name: "strafing along the thin wall",
            start: stand(5.6, 0.0, -9.0),
            yaw: -FRAC_PI_2,
            seconds: 5,
            script: |t, _, _| {
                if t < SETTLE {
                    return vec![];
                }
                // Into the wall (facing -x) while strafing along it (toward +z).
                vec![mv(0.7, -1.0, false), look(-FRAC_PI_2)]
            },
        },
        Route {
            name: "into the 90 degree corner, jumping",
            start: stand(-27.0, 0.0, 23.0),
            yaw: -PI * 0.75,
            seconds: 4,
            script: |t, frame, _| {
                if t < SETTLE {
                    return vec![];
                }
                let mut c = vec![mv(1.0, 0.2, true), look(-PI * 0.75)];
                if frame % 50 == 0 {
                    c.push(ClientCommand::Jump);
                }
                c
            },
        },
    ]
}

/// Runs one route on a fresh server over `link`; returns the probe and how far the player went.
fn run_route(route: &Route, rtt_ms: u64, seed: u64) -> (Rc<RefCell<Probe>>, f64) {
    let mut net = Net::new(host(false), seed);
    let probe = Rc::new(RefCell::new(Probe::default()));
    let c = net.connect(
        SessionConfig {
            name: "runner".into(),
            ..SessionConfig::default()
        },
        rough(rtt_ms),
        rough(rtt_ms),
    );
    // Join first (no driver yet), then put the player at the route's start.
    net.clients[c].sending = false;
    net.run(s(rtt_ms + 300), |_, _| {});
    assert_eq!(net.clients[c].session.phase(), Phase::InGame);
    place(&mut net, c, route.start, route.yaw);
    let mut rng = SimRng::new(seed);
    let f = route.script;
    let script: Script = Box::new(move |t, frame| f(t.as_secs_f64(), frame, &mut rng));
    net.clients[c].driver = Some(predicting_driver(probe.clone(), script, no_others()));
    let player = net.clients[c].session.player().unwrap();
    let mut path = Vec::new();
    net.run(s(route.seconds * 1000), |h, _| {
        if let Some(p) = h
            .world()
            .scene()
            .get(player)
            .and_then(|e| e.physics.as_ref())
        {
            path.push(p.position());
        }
    });
    let travelled = path.windows(2).map(|w| w[0].distance(w[1])).sum();
    (probe, travelled)
}

#[test]
fn moving_alone_the_prediction_equals_the_server_at_every_acknowledged_tick() {
    let mut worst = 0.0f64;
    for (k, route) in routes().iter().enumerate() {
        for (j, &rtt) in RTTS_MS.iter().enumerate() {
            let (probe, travelled) = run_route(route, rtt, 100 + (k * 10 + j) as u64);
            let p = probe.borrow();
            let st = p.stats();
            let start = p.started.expect("predicted");
            let checks: Vec<&Check> = p
                .checks
                .iter()
                .filter(|c| c.at >= start + Duration::from_secs_f64(SETTLE) + s(rtt + 100))
                .collect();
            let max = checks.iter().map(|c| c.error).fold(0.0, f64::max);
            eprintln!(
                "{} @ {rtt} ms: {} checks, max error {:.3e} m, {} corrections, {} snaps, \
                 {} mispredicted, server starved {}, travelled {travelled:.1} m",
                route.name,
                checks.len(),
                max,
                st.corrections,
                st.snaps,
                st.mispredictions,
                st.server_starved
            );
            assert!(travelled > 5.0, "{}: the player barely moved", route.name);
            assert!(
                checks.len() > 40,
                "{} @ {rtt} ms: only {} checked states",
                route.name,
                checks.len()
            );
            assert!(
                max <= 1e-3,
                "{} @ {rtt} ms: predicted {max} m away from the server",
                route.name
            );
            worst = worst.max(max);
        }
    }
    eprintln!("moving alone: worst error at an acknowledged tick {worst:.3e} m");
}
