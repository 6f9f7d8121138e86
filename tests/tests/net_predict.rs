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
use engine_protocol::messages::{ClientCommand, Phase};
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
    /// The highest the ellipsoid centre must get (a climb), if any.
    climbs_to: Option<f64>,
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
            climbs_to: None,
            script: |t, frame, rng| {
                if t < SETTLE {
                    return vec![];
                }
                let mut c = vec![
                    mv(1.0, (t * 1.3).sin() as f32, (t as u32).is_multiple_of(2)),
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
            climbs_to: Some(3.5),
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
            climbs_to: Some(4.5),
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
            climbs_to: None,
            script: |t, _, _| {
                if t < SETTLE {
                    return vec![];
                }
                // Into the wall (facing -x) while strafing along it (toward +z).
                vec![mv(0.7, -1.0, false), look(-FRAC_PI_2)]
            },
        },
        Route {
            name: "onto the jump pad, thrown onto the balcony",
            start: stand(21.0, 0.0, -11.0),
            yaw: PI,
            seconds: 5,
            climbs_to: Some(5.0),
            script: |t, _, _| {
                if t < SETTLE {
                    return vec![];
                }
                // Walk south onto the pad, then let the throw carry the body.
                if t < SETTLE + 0.8 {
                    vec![mv(1.0, 0.0, false), look(PI)]
                } else {
                    vec![mv(0.0, 0.0, false), look(PI)]
                }
            },
        },
        Route {
            name: "through teleporter B, walking on",
            start: stand(28.0, 0.0, -29.0),
            yaw: PI,
            seconds: 4,
            climbs_to: None,
            script: |t, _, _| {
                if t < SETTLE {
                    return vec![];
                }
                vec![mv(1.0, 0.0, false), look(PI)]
            },
        },
        Route {
            name: "into the 90 degree corner, jumping",
            start: stand(-27.0, 0.0, 23.0),
            yaw: -PI * 0.75,
            seconds: 4,
            climbs_to: None,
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
fn run_route(route: &Route, rtt_ms: u64, seed: u64) -> (Rc<RefCell<Probe>>, f64, f64) {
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
    let top = path.iter().map(|p| p.y).fold(f64::MIN, f64::max);
    (probe, travelled, top)
}

#[test]
fn moving_alone_the_prediction_equals_the_server_at_every_acknowledged_tick() {
    let mut worst = 0.0f64;
    for (k, route) in routes().iter().enumerate() {
        for (j, &rtt) in RTTS_MS.iter().enumerate() {
            let (probe, travelled, top) = run_route(route, rtt, 100 + (k * 10 + j) as u64);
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
                 {} mispredicted, {} slipped, server starved {}, travelled {travelled:.1} m",
                route.name,
                checks.len(),
                max,
                st.corrections,
                st.snaps,
                st.mispredictions,
                st.slips,
                st.server_starved
            );
            assert!(travelled > 5.0, "{}: the player barely moved", route.name);
            if let Some(h) = route.climbs_to {
                assert!(top >= h, "{}: got up to {top:.2} m, not {h}", route.name);
            }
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

/// The elevator platform's entity and its logic, for setting up situations.
fn elevator(net: &mut Net) -> EntityId {
    net.host
        .world()
        .scene()
        .iter()
        .find(|e| e.kind == engine_sim::logic::EntityType::Elevator)
        .map(|e| e.id)
        .expect("the arena has an elevator")
}

fn position_of(net: &Net, id: EntityId) -> DVec3 {
    net.host
        .world()
        .scene()
        .get(id)
        .and_then(|e| e.physics.as_ref())
        .map(|p| p.position())
        .expect("exists")
}

#[test]
fn riding_the_elevator_the_rider_is_predicted_with_its_platform() {
    for (j, &rtt) in RTTS_MS.iter().enumerate() {
        let mut net = Net::new(host(false), 300 + j as u64);
        let probe = Rc::new(RefCell::new(Probe::default()));
        let c = net.connect(SessionConfig::default(), rough(rtt), rough(rtt));
        net.clients[c].sending = false;
        net.run(s(rtt + 300), |_, _| {});
        // On the platform (floor 0, top at y = 0) in the shaft.
        place(&mut net, c, stand(27.0, 0.0, 21.0), 0.0);
        // Press use once after settling (the platform's button), then stand and look around.
        let script: Script = Box::new(|t, _| {
            let t = t.as_secs_f64();
            let mut c = vec![look(0.3 * t.sin())];
            if (0.8..0.82).contains(&t) {
                c.push(ClientCommand::Use);
            }
            c
        });
        net.clients[c].driver = Some(predicting_driver(probe.clone(), script, no_others()));
        let lift = elevator(&mut net);
        let player = net.clients[c].session.player().unwrap();
        let mut rode = (f64::MAX, f64::MIN);
        net.run(s(5500), |h, _| {
            let y = h
                .world()
                .scene()
                .get(lift)
                .and_then(|e| e.physics.as_ref())
                .map_or(0.0, |p| p.position().y);
            rode = (rode.0.min(y), rode.1.max(y));
        });
        let top = position_of(&net, player);
        let p = probe.borrow();
        let st = p.stats();
        let start = p.started.unwrap();
        let ride: Vec<&Check> = p
            .checks
            .iter()
            .filter(|c| c.at >= start + s(600 + rtt + 100))
            .collect();
        let max = ride.iter().map(|c| c.error).fold(0.0, f64::max);
        eprintln!(
            "elevator @ {rtt} ms: platform {:.2} -> {:.2} m, rider at y {:.3}, {} checks, max \
             error {max:.3e} m, {} corrections",
            rode.0,
            rode.1,
            top.y,
            ride.len(),
            st.corrections
        );
        assert!(rode.1 - rode.0 > 3.9, "the platform went up: {rode:?}");
        assert!(top.y > 4.8, "the rider went up with it: {top:?}");
        assert!(ride.len() > 100, "{} checks", ride.len());
        assert!(max <= 1e-3, "rider predicted {max} m off at {rtt} ms");
    }
}

#[test]
fn blocked_by_a_crushing_platform_the_prediction_converges() {
    let rtt = 100;
    let mut net = Net::new(host(false), 400);
    let probe = Rc::new(RefCell::new(Probe::default()));
    let c = net.connect(SessionConfig::default(), rough(rtt), rough(rtt));
    net.clients[c].sending = false;
    net.run(s(rtt + 300), |_, _| {});
    place(&mut net, c, stand(27.0, 0.0, 21.0), 0.0);
    // The platform high above at floor 1, then called down onto the player standing under it:
    // it stops on the player's head (the server's crush) while the player walks out west.
    let lift = elevator(&mut net);
    let script: Script = Box::new(|t, _| {
        if t < s(2200) {
            vec![look(-std::f64::consts::FRAC_PI_2)]
        } else {
            vec![mv(1.0, 0.0, false), look(-std::f64::consts::FRAC_PI_2)]
        }
    });
    net.clients[c].driver = Some(predicting_driver(probe.clone(), script, no_others()));
    net.run(s(100), |_, _| {});
    {
        let e = net.host.world_mut().scene_mut().get_mut(lift).unwrap();
        if let Some(p) = e.physics.as_mut() {
            p.set_position(DVec3::new(27.0, 4.0, 21.0));
        }
        if let Some(engine_sim::logic::LogicSocket::Elevator(l)) = e.logic.as_mut() {
            l.floor = 1;
            l.state = engine_protocol::messages::ElevatorPhase::Closed;
        }
    }
    net.run(s(900), |_, _| {});
    let call = net.host.world().tick() + 1;
    {
        let e = net.host.world_mut().scene_mut().get_mut(lift).unwrap();
        if let Some(engine_sim::logic::LogicSocket::Elevator(l)) = e.logic.as_mut() {
            l.target = Some(0);
            l.state = engine_protocol::messages::ElevatorPhase::Closing;
            l.until = call + 6;
        }
    }
    let player = net.clients[c].session.player().unwrap();
    let mut low = f64::MAX;
    let mut health = 100.0f32;
    net.run(s(3500), |h, _| {
        let w = h.world();
        let y = w
            .scene()
            .get(lift)
            .and_then(|e| e.physics.as_ref())
            .map_or(0.0, |p| p.position().y);
        let under = w
            .scene()
            .get(player)
            .and_then(|e| e.physics.as_ref())
            .is_some_and(|p| p.position().x > 26.2);
        if under {
            low = low.min(y);
        }
        health = health.min(w.player_status(player).map_or(100.0, |s| s.health));
    });
    let p = probe.borrow();
    let st = p.stats();
    eprintln!(
        "crush: platform down to {low:.2} m over the player, health {health}, {} corrections, {} \
         mispredicted, largest offset {:.1} mm",
        st.corrections,
        st.mispredictions,
        p.max_offset * 1e3
    );
    assert!(low > 1.9, "the platform stopped on the player: {low}");
    assert!(health < 100.0, "the player was crushed: health {health}");
    assert_offset_decays(&p);
    // And the prediction converges: once out from under the platform, exact again.
    let tail: Vec<&Check> = p
        .checks
        .iter()
        .filter(|c| c.at >= p.started.unwrap() + s(3000))
        .collect();
    let max = tail.iter().map(|c| c.error).fold(0.0, f64::max);
    assert!(
        tail.len() > 20 && max <= 1e-3,
        "after the crush: {max} m over {}",
        tail.len()
    );
    assert!(
        p.offset_at.last().is_some_and(|&(_, o)| o == 0.0),
        "the offset decayed to zero"
    );
}

/// Every correction's visual offset is gone within the smoothing time (unless a later
/// correction restarted it), and none is left at the end.
fn assert_offset_decays(p: &Probe) {
    let smoothing = PredictConfig::default().smoothing;
    let mut corrected_at: Option<Duration> = None;
    for w in p.offset_at.windows(2) {
        if w[1].1 > w[0].1 + 1e-9 || (w[1].1 > 0.0 && w[0].1 == 0.0) {
            corrected_at = Some(w[1].0);
        }
        if let Some(at) = corrected_at {
            assert!(
                w[1].0 < at + smoothing + s(2) || w[1].1 == 0.0,
                "offset {} m left {:?} after the correction at {at:?}",
                w[1].1,
                w[1].0 - at
            );
        }
    }
    assert!(
        p.offset_at.last().is_some_and(|&(_, o)| o == 0.0),
        "the offset decayed to zero"
    );
}

/// A client that only sends `script`'s commands on its own clock (no prediction).
fn plain_driver(mut script: Script) -> Driver {
    let mut clock: Option<CommandClock> = None;
    let mut started = None;
    let mut frames = 0u32;
    Driver(Box::new(
        move |now: Duration, session: &mut ClientSession| {
            if session.phase() != Phase::InGame {
                return;
            }
            let rate = session.welcome().map_or(60, |w| w.tick_rate);
            let clock = clock.get_or_insert_with(|| CommandClock::new(rate));
            let t0 = *started.get_or_insert(now);
            if let Some(own) = session.take_own_state() {
                clock.on_server_queue(now, own.input_backlog, own.input_starved);
            }
            for _ in 0..clock.due(now) {
                let c = script(now - t0, frames);
                frames += 1;
                session.send_input(now, &c);
            }
        },
    ))
}

#[test]
fn pushed_against_another_player_the_correction_converges_and_its_offset_decays() {
    let rtt = 100;
    let mut net = Net::new(host(false), 500);
    let probe = Rc::new(RefCell::new(Probe::default()));
    let a = net.connect(SessionConfig::default(), rough(rtt), rough(rtt));
    let b = net.connect(SessionConfig::default(), rough(rtt), rough(rtt));
    net.clients[a].sending = false;
    net.clients[b].sending = false;
    net.run(s(rtt + 300), |_, _| {});
    place(&mut net, a, stand(0.0, 0.0, -10.0), 0.0);
    place(
        &mut net,
        b,
        stand(-3.0, 0.0, -6.0),
        std::f64::consts::FRAC_PI_2,
    );
    let b_id = net.clients[b].session.player().unwrap();
    // A runs back and forth along z through B's line; B strafes across it, then walks away.
    let script: Script = Box::new(|t, _| {
        let t = t.as_secs_f64();
        if t < SETTLE {
            return vec![];
        }
        let dir = if (((t - SETTLE) / 1.2) as u32).is_multiple_of(2) {
            1.0
        } else {
            -1.0
        };
        vec![mv(dir, 0.0, true), look(0.0)]
    });
    let others = move |session: &mut ClientSession, now: Duration| {
        session
            .entity(now, b_id)
            .map(|e| (e.id, e.position.as_dvec3()))
            .into_iter()
            .collect::<Vec<_>>()
    };
    net.clients[a].driver = Some(predicting_driver(probe.clone(), script, others));
    net.clients[b].driver = Some(plain_driver(Box::new(|t, _| {
        let t = t.as_secs_f64();
        if t > 6.0 {
            // Off to the side, out of A's way.
            return vec![mv(0.0, -1.0, true), look(std::f64::consts::FRAC_PI_2)];
        }
        let dir = if ((t / 0.8) as u32).is_multiple_of(2) {
            1.0
        } else {
            -1.0
        };
        vec![mv(dir, 0.0, false), look(std::f64::consts::FRAC_PI_2)]
    })));
    net.run(s(9000), |_, _| {});
    let p = probe.borrow();
    let st = p.stats();
    let start = p.started.unwrap();
    eprintln!(
        "pushed: {} checks, {} mispredicted, {} corrections ({} snaps), largest offset {:.1} mm",
        st.checked,
        st.mispredictions,
        st.corrections,
        st.snaps,
        p.max_offset * 1e3
    );
    assert!(
        st.mispredictions > 0 && st.corrections > 1,
        "the players met: {st:?}"
    );
    assert_offset_decays(&p);
    // Once B is out of the way, the prediction is exact again.
    let tail: Vec<&Check> = p
        .checks
        .iter()
        .filter(|c| c.at >= start + s(7500))
        .collect();
    let max = tail.iter().map(|c| c.error).fold(0.0, f64::max);
    assert!(
        tail.len() > 20 && max <= 1e-3,
        "after the contact: {max} m over {} checks",
        tail.len()
    );
}

#[test]
fn a_respawn_snaps_with_no_slide_across_the_map() {
    let rtt = 100;
    let mut net = Net::new(host(false), 600);
    let probe = Rc::new(RefCell::new(Probe::default()));
    let c = net.connect(SessionConfig::default(), rough(rtt), rough(rtt));
    net.clients[c].sending = false;
    net.run(s(rtt + 300), |_, _| {});
    // Far from every spawn point.
    place(&mut net, c, stand(-20.0, 0.0, -35.0), 0.0);
    let script: Script = Box::new(|t, _| {
        if t.as_secs_f64() < SETTLE {
            return vec![];
        }
        vec![mv(0.3, 0.3, false)]
    });
    net.clients[c].driver = Some(predicting_driver(probe.clone(), script, no_others()));
    net.run(s(1500), |_, _| {});
    let player = net.clients[c].session.player().unwrap();
    let died_at = net.now;
    let tick = net.host.world().tick();
    if let Some(engine_sim::logic::LogicSocket::Player(p)) = net
        .host
        .world_mut()
        .scene_mut()
        .get_mut(player)
        .and_then(|e| e.logic.as_mut())
    {
        p.vitals.alive = false;
        p.vitals.respawn_at = Some(tick + 30);
    }
    let before = position_of(&net, player);
    net.run(s(2500), |_, _| {});
    let after = position_of(&net, player);
    let p = probe.borrow();
    let st = p.stats();
    assert!(
        before.distance(after) > 10.0,
        "respawned far away: {before:?} -> {after:?}"
    );
    // What was drawn after the death: one jump to the spawn point, no frames in between.
    let shown: Vec<&(Duration, DVec3)> = p.shown.iter().filter(|(t, _)| *t >= died_at).collect();
    let big: Vec<f64> = shown
        .windows(2)
        .map(|w| w[0].1.distance(w[1].1))
        .filter(|&d| d > 0.25)
        .collect();
    eprintln!(
        "respawn: {:.1} m away, {} snaps, drawn steps over 25 cm: {big:?}",
        before.distance(after),
        st.snaps
    );
    assert_eq!(big.len(), 1, "one jump, no slide: {big:?}");
    assert!(big[0] > 10.0);
    let last = shown.last().unwrap().1;
    assert!(
        last.distance(after) < 0.5,
        "drawn at the spawn: {last:?} vs {after:?}"
    );
    assert!(
        st.snaps >= 2,
        "the join's placement and the respawn snapped: {st:?}"
    );
}

/// Hit rate of a shooter whose crosshair is on a strafing target's interpolated position, at
/// `rtt_ms`, with lag compensation capped at `max_unlag_ms` (0: off). Returns the hit rate, the
/// shots and the server's lag compensation counters.
fn strafing_target_hit_rate(
    rtt_ms: u64,
    max_unlag_ms: f64,
) -> (f64, u32, engine_sim::world::WorldStats) {
    let map = engine_content::default_map();
    let world = WorldConfig {
        soldiers: false,
        max_unlag_ms,
        ..WorldConfig::default()
    };
    let mut net = Net::new(
        Host::new(&map, world, HostConfig::default()).unwrap(),
        700 + rtt_ms,
    );
    let shooter = net.connect(SessionConfig::default(), rough(rtt_ms), rough(rtt_ms));
    let target = net.connect(SessionConfig::default(), rough(rtt_ms), rough(rtt_ms));
    net.clients[shooter].sending = false;
    net.clients[target].sending = false;
    net.run(s(rtt_ms + 300), |_, _| {});
    place(&mut net, shooter, stand(0.0, 0.0, -25.0), 0.0);
    place(&mut net, target, stand(0.0, 0.0, -15.0), 0.0);
    let s_id = net.clients[shooter].session.player().unwrap();
    let t_id = net.clients[target].session.player().unwrap();
    // A harmless rifle with no cooldown to speak of: every shot is a trial, nobody dies.
    net.host.world_mut().set_weapon(
        s_id,
        engine_sim::logic::WeaponKind::Hitscan {
            damage: 0.0,
            range: 200.0,
        },
        100_000,
        0.05,
    );
    net.clients[target].driver = Some(plain_driver(Box::new(|t, _| {
        let dir = if ((t.as_secs_f64() / 0.6) as u32).is_multiple_of(2) {
            1.0
        } else {
            -1.0
        };
        vec![mv(0.0, dir, false), look(0.0)]
    })));
    let tally = Rc::new(RefCell::new((0u32, 0u32)));
    let counts = tally.clone();
    let mut clock: Option<CommandClock> = None;
    let mut started = None;
    let mut frames = 0u32;
    net.clients[shooter].driver = Some(Driver(Box::new(move |now, session| {
        if session.phase() != Phase::InGame {
            return;
        }
        let clock = clock.get_or_insert_with(|| CommandClock::new(60));
        let t0 = *started.get_or_insert(now);
        while let Some(e) = session.poll_event() {
            if let engine_client::net::ClientEvent::Game {
                event:
                    engine_protocol::messages::GameEvent::Hit {
                        shooter, target, ..
                    },
                ..
            } = e
                && shooter == s_id
            {
                let mut c = counts.borrow_mut();
                c.0 += 1;
                c.1 += u32::from(target == Some(t_id));
            }
        }
        if let Some(own) = session.take_own_state() {
            clock.on_server_queue(now, own.input_backlog, own.input_starved);
        }
        for _ in 0..clock.due(now) {
            frames += 1;
            let (Some(me), Some(them)) = (session.entity(now, s_id), session.entity(now, t_id))
            else {
                session.send_input(now, &[]);
                continue;
            };
            // The crosshair on the target as drawn.
            let eye = me.position.as_dvec3() + DVec3::Y * 0.7;
            let d = (them.position.as_dvec3() - eye).normalize();
            let mut c = vec![ClientCommand::Look {
                yaw: d.x.atan2(d.z) as f32,
                pitch: d.y.asin() as f32,
            }];
            if now >= t0 + s(1500) && frames.is_multiple_of(6) {
                c.push(ClientCommand::Fire);
            }
            session.send_input(now, &c);
        }
    })));
    net.run(s(12_000), |_, _| {});
    let (shots, hits) = *tally.borrow();
    let stats = net.host.world().stats();
    (f64::from(hits) / f64::from(shots.max(1)), shots, stats)
}

#[test]
fn hitscan_at_100_ms_hits_a_strafing_target_with_lag_compensation() {
    let (on, shots, stats) = strafing_target_hit_rate(100, 250.0);
    let (off, off_shots, _) = strafing_target_hit_rate(100, 0.0);
    let mean_rewind = stats.lagcomp_rewind_ticks as f64 / stats.lagcomp_shots.max(1) as f64;
    eprintln!(
        "RESULT lagcomp_hit_rate_rtt100 {on:.4} ({shots} shots, mean rewind {mean_rewind:.1} \
         ticks)\nRESULT lagcomp_off_hit_rate_rtt100 {off:.4} ({off_shots} shots)"
    );
    assert!(
        shots > 100 && off_shots > 100,
        "{shots} and {off_shots} shots"
    );
    assert!(on >= 0.99, "hit rate with lag compensation {on}");
    assert!(
        off < 0.8,
        "without it the shooter must lead the target: {off}"
    );
    assert_eq!(
        stats.lagcomp_capped, 0,
        "100 ms is within the cap: {stats:?}"
    );
    assert!(stats.lagcomp_shots as u32 >= shots * 9 / 10, "{stats:?}");
}

#[test]
fn at_400_ms_the_rewind_is_capped_at_250_ms() {
    let (rate, shots, stats) = strafing_target_hit_rate(400, 250.0);
    let mean_rewind = stats.lagcomp_rewind_ticks as f64 / stats.lagcomp_shots.max(1) as f64;
    eprintln!(
        "400 ms: hit rate {rate:.3} over {shots} shots, {} of {} shots capped, mean rewind \
         {mean_rewind:.1} ticks",
        stats.lagcomp_capped, stats.lagcomp_shots
    );
    assert!(shots > 50);
    assert!(
        stats.lagcomp_capped as f64 >= 0.9 * stats.lagcomp_shots as f64,
        "{stats:?}"
    );
    // 250 ms at 60 Hz is 15 ticks: no shot went further back.
    assert!(mean_rewind <= 15.0 + 1e-9, "{mean_rewind}");
}
