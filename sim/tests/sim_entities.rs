//! Scenario tests of the entities the default map brings to life: players, the elevator (with a
//! blocked rider), soldiers (line of sight through the physics octree), weapons (hitscan and
//! projectiles), the game rule and trigger volumes. Each asserts outcomes: positions, health,
//! events.

use engine_protocol::EntityId;
use engine_protocol::messages::ElevatorPhase;
use engine_sim::command::{Command, Input};
use engine_sim::events::{Event, RejectReason};
use engine_sim::logic::{LogicSocket, Query, Value, WeaponKind};
use engine_sim::physics_socket::{Body, PhysicsCommand};
use engine_sim::world::{World, WorldConfig};
use glam::DVec3;

struct Game {
    world: World,
    events: Vec<Event>,
}

impl Game {
    fn new(config: WorldConfig) -> Self {
        let world = World::new(engine_content::default_map_ref(), config).expect("arena loads");
        Self {
            world,
            events: Vec::new(),
        }
    }

    fn without_soldiers() -> Self {
        Self::new(WorldConfig {
            soldiers: false,
            ..WorldConfig::default()
        })
    }

    fn step(&mut self, inputs: &[Input]) -> Vec<Event> {
        let tick = self.world.tick() + 1;
        let e = self.world.step(tick, inputs);
        self.events.extend(e.iter().cloned());
        e
    }

    /// One tick in which `entity` (controlled by `client`) looks at `yaw`, `pitch` and fires.
    fn aim_and_fire(&mut self, client: u32, entity: EntityId, yaw: f64, pitch: f64) -> Vec<Event> {
        self.step(&[
            input(
                client,
                entity,
                Command::Look {
                    yaw: yaw as f32,
                    pitch: pitch as f32,
                },
            ),
            input(client, entity, Command::Fire),
        ])
    }

    fn run(&mut self, ticks: usize, mut inputs: impl FnMut(u64) -> Vec<Input>) {
        for _ in 0..ticks {
            let i = inputs(self.world.tick());
            self.step(&i);
        }
    }

    /// Puts the entity's feet at `feet` facing `yaw`.
    fn place(&mut self, id: EntityId, feet: DVec3, yaw: f64) {
        let p = self
            .world
            .scene_mut()
            .get_mut(id)
            .unwrap()
            .physics
            .as_mut()
            .unwrap();
        p.action(PhysicsCommand::Teleport(
            feet + DVec3::new(0.0, 0.9 * 1.001 + 1e-3, 0.0),
        ));
        p.set_angle(yaw, 0.0);
    }

    fn position(&self, id: EntityId) -> DVec3 {
        self.world.position(id).expect("a body")
    }

    fn velocity(&self, id: EntityId) -> DVec3 {
        self.world
            .scene()
            .get(id)
            .unwrap()
            .physics
            .as_ref()
            .unwrap()
            .velocity()
    }

    fn value(&self, id: EntityId, q: Query) -> Value {
        self.world
            .scene()
            .get(id)
            .unwrap()
            .logic
            .as_ref()
            .unwrap()
            .get_value(q, 0)
    }

    fn health(&self, id: EntityId) -> f64 {
        self.value(id, Query::Health).as_f64().unwrap()
    }

    /// Where the first explosion so far went off.
    fn first_explosion(&self) -> Option<DVec3> {
        self.events.iter().find_map(|e| match e {
            Event::Exploded { point, .. } => Some(*point),
            _ => None,
        })
    }

    fn weapon_of(&self, id: EntityId) -> EntityId {
        match self.world.scene().get(id).unwrap().logic.as_ref().unwrap() {
            LogicSocket::Player(p) => p.weapon.unwrap(),
            LogicSocket::Soldier(s) => s.weapon.unwrap(),
            _ => panic!("no weapon"),
        }
    }

    fn named(&self, name: &str) -> EntityId {
        self.world
            .scene()
            .find_by_name(name)
            .unwrap_or_else(|| panic!("no entity {name}"))
    }
}

fn input(client: u32, entity: EntityId, command: Command) -> Input {
    Input {
        client,
        entity,
        command,
    }
}

#[test]
fn player_walks_at_walk_speed_jumps_and_lands() {
    let mut g = Game::without_soldiers();
    let p = g.world.add_player(0);
    g.place(p, DVec3::new(22.0, 0.0, -10.0), 0.0);
    g.run(30, |_| vec![]);
    let start = g.position(p);
    g.run(120, |_| {
        vec![
            input(
                0,
                p,
                Command::Look {
                    yaw: 0.0,
                    pitch: 0.0,
                },
            ),
            input(
                0,
                p,
                Command::Move {
                    forward: 1.0,
                    strafe: 0.0,
                    run: false,
                },
            ),
        ]
    });
    let v = g.velocity(p);
    assert!(
        (v.z - 5.0).abs() < 0.05 && v.x.abs() < 1e-9,
        "walk speed reached: {v:?}"
    );
    let walked = g.position(p) - start;
    assert!(walked.z > 8.0 && walked.z < 10.0, "{walked:?}");
    assert!((g.position(p).y - start.y).abs() < 1e-6, "flat ground");
    // Jump: rises about v²/2g = 1.27 m, then lands on the same floor.
    let ground = g.position(p).y;
    g.step(&[input(0, p, Command::Jump)]);
    let mut peak = ground;
    for _ in 0..90 {
        g.step(&[]);
        peak = peak.max(g.position(p).y);
    }
    assert!(
        (peak - ground - 25.0 / (2.0 * 9.81)).abs() < 0.05,
        "jump height {}",
        peak - ground
    );
    assert!((g.position(p).y - ground).abs() < 1e-6, "landed");
}

#[test]
fn look_angles_are_clamped_and_malformed_commands_counted() {
    let mut g = Game::without_soldiers();
    let p = g.world.add_player(0);
    let q = g.world.add_player(1);
    g.step(&[input(
        0,
        p,
        Command::Look {
            yaw: 0.5,
            pitch: 3.0,
        },
    )]);
    let phys = g.world.scene().get(p).unwrap().physics.as_ref().unwrap();
    assert!((phys.pitch - 89f64.to_radians()).abs() < 1e-9);
    let before = g.position(p);
    let events = g.step(&[
        input(
            0,
            p,
            Command::Look {
                yaw: f32::NAN,
                pitch: 0.0,
            },
        ),
        input(
            0,
            p,
            Command::Move {
                forward: 1e9,
                strafe: f32::NEG_INFINITY,
                run: true,
            },
        ),
        input(
            0,
            p,
            Command::Move {
                forward: 1e9,
                strafe: -1e9,
                run: true,
            },
        ),
        input(0, q, Command::Fire),
        input(
            0,
            p,
            Command::Damage {
                amount: 1000.0,
                source: None,
            },
        ),
    ]);
    let s = g.world.stats();
    assert_eq!(s.rejected_non_finite, 2);
    // The first look's pitch and the in-range-after-clamping move: the world's one validation
    // counts every clamped value, as the server's network layer does.
    assert_eq!(s.commands_clamped, 2);
    assert_eq!(s.rejected_not_owner, 1);
    assert_eq!(s.rejected_unsupported, 1);
    // One refusal per refused input, in input order (a run of inputs to one entity is handed
    // to its logic in one visit, with its refusals where they fall).
    let refused: Vec<(EntityId, RejectReason)> = events
        .iter()
        .filter_map(|e| match e {
            Event::CommandRejected { entity, reason, .. } => Some((*entity, *reason)),
            _ => None,
        })
        .collect();
    assert_eq!(
        refused,
        vec![
            (p, RejectReason::NonFinite),
            (p, RejectReason::NonFinite),
            (q, RejectReason::NotOwner),
            (p, RejectReason::Unsupported),
        ]
    );
    assert_eq!(g.health(p), 100.0, "a client cannot deal damage by command");
    // The clamped move is a normal full-speed run, not a launch.
    g.run(60, |_| {
        vec![input(
            0,
            p,
            Command::Move {
                forward: 1e9,
                strafe: -1e9,
                run: true,
            },
        )]
    });
    let v = g.velocity(p);
    // Run speed 8 m/s; turning while accelerating may add a hair on top, never a launch.
    assert!(v.length() <= 8.0 * 1.01, "{v:?}");
    assert!(g.position(p).is_finite() && g.position(p) != before);
}

#[test]
fn hitscan_hits_exactly_the_nearest_entity_and_walls_stop_it() {
    let mut g = Game::without_soldiers();
    let shooter = g.world.add_player(0);
    let near = g.world.add_player(1);
    let far = g.world.add_player(2);
    g.place(shooter, DVec3::new(15.0, 0.0, -15.0), 0.0);
    g.place(near, DVec3::new(15.0, 0.0, -10.0), 0.0);
    g.place(far, DVec3::new(15.0, 0.0, -5.0), 0.0);
    g.run(10, |_| vec![]);
    let events = g.step(&[input(0, shooter, Command::Fire)]);
    assert!(
        events
            .iter()
            .any(|e| matches!(e, Event::Hit { target: Some(t), .. } if *t == near)),
        "{events:?}"
    );
    assert_eq!(g.health(near), 75.0);
    assert_eq!(g.health(far), 100.0);
    assert_eq!(g.value(g.weapon_of(shooter), Query::Ammo), Value::Int(49));
    // Behind the 1 cm wall at x = 5 nobody is hit.
    g.place(near, DVec3::new(2.0, 0.0, -5.0), 0.0);
    g.place(far, DVec3::new(20.0, 0.0, 20.0), 0.0);
    g.place(
        shooter,
        DVec3::new(8.0, 0.0, -5.0),
        -std::f64::consts::FRAC_PI_2,
    );
    g.run(20, |_| vec![]);
    let events = g.aim_and_fire(0, shooter, -std::f64::consts::FRAC_PI_2, 0.0);
    let hit = events
        .iter()
        .find_map(|e| match e {
            Event::Hit { target, point, .. } => Some((*target, *point)),
            _ => None,
        })
        .expect("fired");
    assert_eq!(hit.0, None);
    assert!(
        (hit.1.unwrap().x - 5.01).abs() < 1e-6,
        "stopped by the wall: {hit:?}"
    );
    assert_eq!(g.health(near), 75.0);
}

#[test]
fn death_frag_and_respawn() {
    let mut g = Game::new(WorldConfig {
        soldiers: false,
        respawn_delay_s: 1.0,
        ..WorldConfig::default()
    });
    let shooter = g.world.add_player(0);
    let victim = g.world.add_player(1);
    g.place(shooter, DVec3::new(15.0, 0.0, -15.0), 0.0);
    g.place(victim, DVec3::new(15.0, 0.0, -10.0), 0.0);
    g.run(10, |_| vec![]);
    for _ in 0..4 {
        g.step(&[input(0, shooter, Command::Fire)]);
        g.run(15, |_| vec![]);
    }
    assert_eq!(g.value(victim, Query::Alive), Value::Bool(false));
    assert_eq!(g.value(shooter, Query::Frags), Value::Int(1));
    assert!(
        g.events
            .iter()
            .any(|e| matches!(e, Event::Died { victim: v, .. } if *v == victim))
    );
    g.run(70, |_| vec![]);
    assert_eq!(g.value(victim, Query::Alive), Value::Bool(true));
    assert_eq!(g.health(victim), 100.0);
    let respawned = g.events.iter().find_map(|e| match e {
        Event::Respawned { entity, position } if *entity == victim => Some(*position),
        _ => None,
    });
    assert!(
        respawned.is_some_and(|p| (p - DVec3::new(15.0, 0.9, -10.0)).length() > 1.0),
        "moved to a spawn point"
    );
}

#[test]
fn fast_projectile_does_not_pass_through_the_thin_slab_and_deals_radius_damage() {
    let mut g = Game::without_soldiers();
    let shooter = g.world.add_player(0);
    let victim = g.world.add_player(1);
    g.world.set_weapon(
        shooter,
        WeaponKind::Launcher {
            speed: 400.0,
            damage: 80.0,
            radius: 3.0,
        },
        10,
        0.5,
    );
    // Shooter on the ground beside the slab, looking straight up under it: the rocket hits the
    // slab's underside at y = 2.99 despite moving 6.7 m per tick.
    g.place(shooter, DVec3::new(4.0, 0.0, -20.0), 0.0);
    g.place(victim, DVec3::new(4.0, 0.0, -21.0), 0.0);
    g.run(10, |_| vec![]);
    g.aim_and_fire(0, shooter, 0.0, 1.55);
    g.run(30, |_| vec![]);
    let boom = g.first_explosion().expect("exploded");
    assert!(
        (boom.y - (2.99 - 0.1)).abs() < 1e-3,
        "hit the slab underside (centre one radius below): {boom:?}"
    );
    let d = (g.position(victim) - boom).length();
    assert!(d < 3.0);
    assert!(
        g.health(victim) < 100.0 && g.health(victim) > 100.0 - 80.0,
        "radius damage with fall-off: {}",
        g.health(victim)
    );
    assert!(
        g.world
            .scene()
            .iter()
            .all(|e| !matches!(e.logic, Some(LogicSocket::Projectile(_)))),
        "projectile removed"
    );
}

/// A rocket is swept against the characters near its path (from the index), not every living
/// one: fired down a row through a full server, it explodes on the first player in its path,
/// not on the one beside the path nor the one behind.
#[test]
fn a_rocket_through_a_crowd_explodes_on_the_first_player_in_its_path() {
    let mut g = Game::without_soldiers();
    let shooter = g.world.add_player(0);
    let beside = g.world.add_player(1);
    let target = g.world.add_player(2);
    let behind = g.world.add_player(3);
    let crowd: Vec<EntityId> = (4..304).map(|c| g.world.add_player(c)).collect();
    g.world.set_weapon(
        shooter,
        WeaponKind::Launcher {
            speed: 40.0,
            damage: 30.0,
            radius: 1.0,
        },
        10,
        0.5,
    );
    let east = std::f64::consts::FRAC_PI_2;
    g.place(shooter, DVec3::new(-30.0, 0.0, -32.0), east);
    g.place(beside, DVec3::new(-26.0, 0.0, -30.5), 0.0);
    g.place(target, DVec3::new(-20.0, 0.0, -32.0), 0.0);
    g.place(behind, DVec3::new(-14.0, 0.0, -32.0), 0.0);
    g.run(10, |_| vec![]);
    g.aim_and_fire(0, shooter, east, 0.0);
    g.run(40, |_| vec![]);
    let boom = g.first_explosion().expect("exploded");
    let t = g.position(target);
    for &c in &crowd {
        if (g.position(c) - boom).length() < 3.0 {
            eprintln!("crowd {c:?} at {:?}", g.position(c));
        }
    }
    assert!(
        boom.x > t.x - 0.6 && boom.x < t.x - 0.2 && (boom.z + 32.0).abs() < 0.05,
        "exploded at {boom:?}, the target stands at {t:?}"
    );
    assert!(g.health(target) < 100.0, "the target took the blast");
    assert_eq!(
        g.health(beside),
        100.0,
        "beside the path, 6 m from the blast"
    );
    assert_eq!(g.health(behind), 100.0);
    assert!(crowd.iter().all(|&c| g.health(c) == 100.0));
}

#[test]
fn soldier_behind_a_wall_never_fires_and_with_line_of_sight_it_does() {
    let mut g = Game::new(WorldConfig::default());
    let soldier = g.named("soldier_0");
    let player = g.world.add_player(0);
    if let Some(LogicSocket::Soldier(s)) =
        g.world.scene_mut().get_mut(soldier).unwrap().logic.as_mut()
    {
        s.waypoints.clear();
    }
    for other in ["soldier_1", "soldier_2", "soldier_3"] {
        let id = g.named(other);
        g.world.scene_mut().despawn(id);
    }
    // The 1 cm wall at x = 5 (z ∈ [−10, 0]) stands between them.
    g.place(
        soldier,
        DVec3::new(8.0, 0.0, -5.0),
        -std::f64::consts::FRAC_PI_2,
    );
    g.place(
        player,
        DVec3::new(2.0, 0.0, -5.0),
        std::f64::consts::FRAC_PI_2,
    );
    g.run(300, |_| vec![]);
    assert!(
        !g.events
            .iter()
            .any(|e| matches!(e, Event::Fired { shooter, .. } if *shooter == soldier)),
        "fired through a wall"
    );
    assert_eq!(g.health(player), 100.0);
    // Clear line of sight past the end of the wall.
    g.place(
        soldier,
        DVec3::new(8.0, 0.0, -13.0),
        -std::f64::consts::FRAC_PI_2,
    );
    g.place(
        player,
        DVec3::new(2.0, 0.0, -13.0),
        std::f64::consts::FRAC_PI_2,
    );
    g.events.clear();
    g.run(120, |_| vec![]);
    let shots = g
        .events
        .iter()
        .filter(|e| matches!(e, Event::Fired { shooter, .. } if *shooter == soldier))
        .count();
    assert!(
        (2..=4).contains(&shots),
        "cooldown 0.6 s over 2 s: {shots} shots"
    );
    assert!(g.health(player) < 100.0, "hit");
    // Shot back, it dies and later respawns at its spawn point.
    g.world.set_weapon(
        player,
        WeaponKind::Hitscan {
            damage: 100.0,
            range: 100.0,
        },
        5,
        0.1,
    );
    g.aim_and_fire(0, player, std::f64::consts::FRAC_PI_2, 0.0);
    assert_eq!(g.value(soldier, Query::Alive), Value::Bool(false));
    g.run(300, |_| vec![]);
    assert_eq!(g.value(soldier, Query::Alive), Value::Bool(true));
}

#[test]
fn soldier_patrols_its_waypoints() {
    let mut g = Game::new(WorldConfig::default());
    let soldier = g.named("soldier_1");
    let waypoints = match g
        .world
        .scene()
        .get(soldier)
        .unwrap()
        .logic
        .as_ref()
        .unwrap()
    {
        LogicSocket::Soldier(s) => s.waypoints.clone(),
        _ => unreachable!(),
    };
    assert!(waypoints.len() >= 2);
    let mut visited = vec![false; waypoints.len()];
    for _ in 0..60 * 60 {
        g.step(&[]);
        let p = g.position(soldier);
        for (i, w) in waypoints.iter().enumerate() {
            if DVec3::new(p.x - w.x, 0.0, p.z - w.z).length() < 0.6 {
                visited[i] = true;
            }
        }
    }
    assert!(visited.iter().all(|v| *v), "visited {visited:?}");
}

fn elevator_state(g: &Game, e: EntityId) -> ElevatorPhase {
    match g.value(e, Query::ElevatorState) {
        Value::Elevator(s) => s,
        v => panic!("{v:?}"),
    }
}

#[test]
fn elevator_cycle_carries_its_rider_up_and_closes_its_doors() {
    let mut g = Game::without_soldiers();
    let lift = g.named("elevator");
    let rider = g.world.add_player(0);
    g.place(rider, DVec3::new(27.0, 0.0, 21.0), 0.0);
    g.run(30, |_| vec![]);
    assert_eq!(g.value(lift, Query::ElevatorFloor), Value::Int(0));
    g.step(&[input(0, rider, Command::Use)]);
    assert_eq!(elevator_state(&g, lift), ElevatorPhase::Closing);
    g.run(4 * 60, |_| vec![]);
    assert_eq!(g.value(lift, Query::ElevatorFloor), Value::Int(1));
    let top = g
        .world
        .scene()
        .get(lift)
        .unwrap()
        .physics
        .as_ref()
        .unwrap()
        .position()
        .y;
    assert!((top - 4.0).abs() < 1e-9, "arrived exactly: {top}");
    assert!(
        (g.position(rider).y - (4.0 + 0.9 * 1.001)).abs() < 2e-3,
        "carried: {:?}",
        g.position(rider)
    );
    // It waits, opens, and closes the doors after the timeout.
    g.run(7 * 60, |_| vec![]);
    assert_eq!(elevator_state(&g, lift), ElevatorPhase::Closed);
    let states: Vec<ElevatorPhase> = g
        .events
        .iter()
        .filter_map(|e| match e {
            Event::Elevator { state, .. } => Some(*state),
            _ => None,
        })
        .collect();
    assert_eq!(
        states,
        vec![
            ElevatorPhase::Closing,
            ElevatorPhase::Moving,
            ElevatorPhase::Waiting,
            ElevatorPhase::Open,
            ElevatorPhase::Closed
        ]
    );
}

#[test]
fn trigger_volume_calls_the_elevator_and_reports_enter_and_exit() {
    let mut g = Game::without_soldiers();
    let lift = g.named("elevator");
    let trigger = g.named("trigger_elevator_1");
    // Send the lift up first, then walk into the top floor's call trigger from the corridor.
    g.world
        .scene_mut()
        .get_mut(lift)
        .unwrap()
        .physics
        .as_mut()
        .unwrap()
        .set_position(DVec3::new(27.0, 0.0, 21.0));
    let p = g.world.add_player(0);
    g.place(p, DVec3::new(22.0, 4.0, 21.0), std::f64::consts::FRAC_PI_2);
    g.run(20, |_| vec![]);
    g.run(60, |_| {
        vec![input(
            0,
            p,
            Command::Move {
                forward: 1.0,
                strafe: 0.0,
                run: false,
            },
        )]
    });
    assert!(g.events.iter().any(|e| matches!(e, Event::TriggerEnter { trigger: t, entity } if *t == trigger && *entity == p)), "entered");
    assert!(g.events.iter().any(|e| matches!(e, Event::Elevator { elevator, state: ElevatorPhase::Closing, .. } if *elevator == lift)), "called");
    g.run(60, |_| {
        vec![input(
            0,
            p,
            Command::Move {
                forward: -1.0,
                strafe: 0.0,
                run: false,
            },
        )]
    });
    assert!(g.events.iter().any(|e| matches!(e, Event::TriggerExit { trigger: t, entity } if *t == trigger && *entity == p)), "left");
}

#[test]
fn a_blocked_elevator_crushes_instead_of_squeezing() {
    let mut g = Game::without_soldiers();
    let lift = g.named("elevator");
    let rider = g.world.add_player(0);
    let below = g.world.add_player(1);
    // Lift parked at the top; one player waits under it in the shaft, the rider calls it down.
    g.world
        .scene_mut()
        .get_mut(lift)
        .unwrap()
        .physics
        .as_mut()
        .unwrap()
        .set_position(DVec3::new(27.0, 4.0, 21.0));
    if let Some(LogicSocket::Elevator(l)) =
        g.world.scene_mut().get_mut(lift).unwrap().logic.as_mut()
    {
        l.floor = 1;
    }
    g.place(rider, DVec3::new(27.0, 4.0, 21.0), 0.0);
    g.place(below, DVec3::new(27.0, 0.0, 21.0), 0.0);
    g.run(20, |_| vec![]);
    g.step(&[input(0, rider, Command::Use)]);
    let mut lowest = f64::INFINITY;
    for _ in 0..3 * 60 {
        g.step(&[]);
        let bottom = g
            .world
            .scene()
            .get(lift)
            .unwrap()
            .physics
            .as_ref()
            .unwrap()
            .position()
            .y
            - 0.2;
        lowest = lowest.min(bottom);
        if g.value(below, Query::Alive) == Value::Bool(true) {
            let head = g.position(below).y + 0.9;
            assert!(
                bottom >= head - 1e-3,
                "platform at {bottom} squeezed the player whose head is at {head}"
            );
        }
    }
    assert!(g.events.iter().any(
        |e| matches!(e, Event::Crushed { mover, rider } if *mover == lift && *rider == below)
    ));
    assert!(g.health(below) < 100.0, "crush damage");
    assert!(lowest > 1.7, "stopped above the player: {lowest}");
}

#[test]
fn the_match_ends_at_the_frag_limit_and_restarts() {
    let mut g = Game::new(WorldConfig {
        soldiers: false,
        frag_limit: 2,
        respawn_delay_s: 0.5,
        restart_delay_s: 1.0,
        ..WorldConfig::default()
    });
    let shooter = g.world.add_player(0);
    let victim = g.world.add_player(1);
    g.world.set_weapon(
        shooter,
        WeaponKind::Hitscan {
            damage: 200.0,
            range: 100.0,
        },
        10,
        0.1,
    );
    for _ in 0..2 {
        g.run(40, |_| vec![]);
        assert_eq!(g.value(victim, Query::Alive), Value::Bool(true));
        g.place(shooter, DVec3::new(15.0, 0.0, -15.0), 0.0);
        g.place(victim, DVec3::new(15.0, 0.0, -10.0), 0.0);
        g.run(10, |_| vec![]);
        g.aim_and_fire(0, shooter, 0.0, 0.0);
    }
    g.run(2, |_| vec![]);
    let over = g.events.iter().find_map(|e| match e {
        Event::MatchOver { winner, frags } => Some((*winner, *frags)),
        _ => None,
    });
    assert_eq!(over, Some((Some(shooter), 2)));
    g.run(70, |_| vec![]);
    assert!(g.events.iter().any(|e| matches!(e, Event::MatchRestarted)));
    assert_eq!(g.value(shooter, Query::Frags), Value::Int(0));
    let rule = g.world.rule().unwrap();
    assert!(matches!(
        g.value(rule, Query::MatchState),
        Value::Match(engine_sim::logic::MatchState::Playing)
    ));
}

#[test]
fn weapon_child_follows_its_holder() {
    let mut g = Game::without_soldiers();
    let p = g.world.add_player(0);
    g.place(p, DVec3::new(20.0, 0.0, -8.0), 0.0);
    g.run(60, |_| {
        vec![input(
            0,
            p,
            Command::Move {
                forward: 1.0,
                strafe: 0.0,
                run: true,
            },
        )]
    });
    let w = g.weapon_of(p);
    let wp = g.world.scene().get(w).unwrap().physics.as_ref().unwrap();
    assert!(matches!(wp.body, Body::Attached { .. }));
    assert!((wp.position() - g.position(p)).length() < 1.0);
    assert_eq!(g.world.scene().get(w).unwrap().parent, Some(p));
    g.world.remove_player(0);
    assert!(
        g.world.scene().get(w).is_none(),
        "children leave with their parent"
    );
}

/// A shooter at (15, -15) facing +z and a target 10 m in front of it at (15, -5), the shooter
/// holding a rifle with no cooldown (every shot its own tick), settled for 5 ticks.
fn duel() -> (Game, EntityId, EntityId) {
    let mut g = Game::without_soldiers();
    let shooter = g.world.add_player(0);
    let target = g.world.add_player(1);
    g.place(shooter, DVec3::new(15.0, 0.0, -15.0), 0.0);
    g.place(target, DVec3::new(15.0, 0.0, -5.0), 0.0);
    let rifle = WeaponKind::Hitscan {
        damage: 1.0,
        range: 200.0,
    };
    g.world.set_weapon(shooter, rifle, 1000, 0.0);
    g.run(5, |_| vec![]);
    (g, shooter, target)
}

/// One tick in which `shooter` looks along +z and fires, seeing `view` (none: the present);
/// the entity hit.
fn fire_at_view(
    g: &mut Game,
    shooter: EntityId,
    view: Option<engine_sim::command::ViewTime>,
) -> Option<EntityId> {
    let mut inputs = vec![input(
        0,
        shooter,
        Command::Look {
            yaw: 0.0,
            pitch: 0.0,
        },
    )];
    if let Some(v) = view {
        inputs.push(input(0, shooter, Command::View(v)));
    }
    inputs.push(input(0, shooter, Command::Fire));
    let events = g.step(&inputs);
    events
        .iter()
        .find_map(|e| match e {
            Event::Hit { target, .. } => Some(*target),
            _ => None,
        })
        .expect("the shot was fired")
}

/// Lag compensation: a shot names the tick its shooter was seeing, and hitscan is resolved
/// against the characters as they were then — within `max_unlag_ms`, never against a target
/// dead (or not yet respawned) at that tick, walls included.
#[test]
fn hitscan_is_resolved_at_the_shooters_view_within_the_cap() {
    use engine_sim::command::ViewTime;
    let view = |tick: u64, frac: u8| {
        Some(ViewTime {
            tick: tick as u32,
            frac,
        })
    };
    let (mut g, shooter, target) = duel();
    // The target strafes along +x at 1 m per tick.
    let start = g.world.tick();
    for k in 1..=10u64 {
        g.place(target, DVec3::new(15.0 + k as f64, 0.0, -5.0), 0.0);
        g.step(&[]);
    }
    // Aimed straight ahead (+z): the target stood there at `start` (x = 15), and is now at 25.
    // Unlagged, the shot misses (the target has moved on).
    let target_now = g.position(target);
    assert!((target_now.x - 25.0).abs() < 1e-9, "{target_now:?}");
    assert_eq!(fire_at_view(&mut g, shooter, None), None);
    // Seen at `start`, the shot hits — the target is still at x = 25 now.
    assert_eq!(fire_at_view(&mut g, shooter, view(start, 0)), Some(target));
    let after = g.position(target);
    assert_eq!(
        (after.x, after.z),
        (target_now.x, target_now.z),
        "rewinding moves nobody"
    );
    // A quarter tick after `start` it was at 15.25 (interpolated): inside its 0.4 m radius;
    // three quarters after, at 15.75: out of reach of a shot along x = 15.
    assert_eq!(fire_at_view(&mut g, shooter, view(start, 64)), Some(target));
    assert_eq!(fire_at_view(&mut g, shooter, view(start, 192)), None);
    let stats = g.world.stats();
    assert_eq!(stats.lagcomp_shots, 3, "{stats:?}");
    assert_eq!(stats.lagcomp_capped, 0, "{stats:?}");

    // Beyond the cap (250 ms = 15 ticks at 60 Hz): rewound to the cap, not further. The target
    // stood at x = 15 thirty ticks ago; the shot is resolved 15 ticks ago, when it was gone.
    let (mut g, shooter, target) = duel();
    let seen = g.world.tick();
    g.place(target, DVec3::new(30.0, 0.0, -5.0), 0.0);
    g.run(30, |_| vec![]);
    assert_eq!(fire_at_view(&mut g, shooter, view(seen, 0)), None);
    let stats = g.world.stats();
    assert_eq!((stats.lagcomp_shots, stats.lagcomp_capped), (1, 1));
    assert_eq!(stats.lagcomp_rewind_ticks, 15, "{stats:?}");

    // A target dead at the rewound tick is not hit, though it stands there alive now.
    let (mut g, shooter, target) = duel();
    let set_alive = |g: &mut Game, alive: bool| {
        if let Some(LogicSocket::Player(p)) = g
            .world
            .scene_mut()
            .get_mut(target)
            .and_then(|e| e.logic.as_mut())
        {
            p.vitals.alive = alive;
            p.vitals.respawn_at = None;
        }
    };
    set_alive(&mut g, false);
    g.step(&[]);
    let dead_at = g.world.tick();
    set_alive(&mut g, true);
    g.run(3, |_| vec![]);
    assert_eq!(
        fire_at_view(&mut g, shooter, view(dead_at, 0)),
        None,
        "dead then"
    );
    let alive_again = g.world.tick() - 1;
    assert_eq!(
        fire_at_view(&mut g, shooter, view(alive_again, 0)),
        Some(target)
    );
    // The static world shields a rewound target as it does a present one: the thin wall at
    // x = 5 stands between.
    g.place(target, DVec3::new(2.0, 0.0, -5.0), 0.0);
    g.place(
        shooter,
        DVec3::new(8.0, 0.0, -5.0),
        -std::f64::consts::FRAC_PI_2,
    );
    g.run(3, |_| vec![]);
    let behind_wall = g.world.tick();
    g.place(target, DVec3::new(2.0, 0.0, 20.0), 0.0);
    g.run(3, |_| vec![]);
    let mut inputs = vec![input(
        0,
        shooter,
        Command::Look {
            yaw: -std::f64::consts::FRAC_PI_2 as f32,
            pitch: 0.0,
        },
    )];
    inputs.push(input(
        0,
        shooter,
        Command::View(ViewTime {
            tick: behind_wall as u32,
            frac: 0,
        }),
    ));
    inputs.push(input(0, shooter, Command::Fire));
    let events = g.step(&inputs);
    let hit = events
        .iter()
        .find_map(|e| match e {
            Event::Hit { target, point, .. } => Some((*target, *point)),
            _ => None,
        })
        .expect("fired");
    assert_eq!(hit.0, None, "the wall stops a rewound shot");
    assert!((hit.1.unwrap().x - 5.01).abs() < 1e-6, "{hit:?}");
}
