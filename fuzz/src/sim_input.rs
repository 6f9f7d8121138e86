//! Client inputs into the simulation: what a client's datagrams can do to the world. Two
//! players join the default arena (soldiers on); records are tag 0/1 a datagram from player
//! 0/1 (decoded and verified as the session does, then through that player's
//! `InputValidator`), 2 time passing, 3 a tick (the validators drained into `World::step`), 4
//! raw `Input`s in postcard (any client, any entity, any command — the server-internal ones
//! too) handed to `World::step` directly, past the validator, to test the world's own checks.
//! Asserted: no panic; the validator only emits finite, clamped commands; after every tick
//! every entity's position, velocity, yaw and pitch are finite and the pitch within its limit.

use std::sync::OnceLock;
use std::time::Duration;

use engine_content::{MapData, default_map};
use engine_protocol::messages::{ClientDatagram, Phase};
use engine_server::net::input::{InputLimits, InputValidator};
use engine_sim::command::{Command, Input};
use engine_sim::physics_socket::MAX_PITCH;
use engine_sim::world::{World, WorldConfig};

use crate::records::{Records, millis};

/// Ticks one input may run (bounds the time one input takes).
pub const MAX_TICKS: usize = 48;

fn map() -> &'static MapData {
    static MAP: OnceLock<MapData> = OnceLock::new();
    MAP.get_or_init(default_map)
}

fn check_command(c: &Command) {
    match *c {
        Command::Move {
            forward, strafe, ..
        } => assert!(
            (-1.0..=1.0).contains(&forward) && (-1.0..=1.0).contains(&strafe),
            "validator let through {c:?}"
        ),
        Command::Look { yaw, pitch } => assert!(
            yaw.is_finite()
                && (-std::f32::consts::FRAC_PI_2..=std::f32::consts::FRAC_PI_2).contains(&pitch),
            "validator let through {c:?}"
        ),
        Command::Damage { .. } | Command::Kill { .. } | Command::Call { .. } => {
            panic!("validator produced {c:?}")
        }
        Command::Jump | Command::Fire | Command::Use | Command::Respawn | Command::View(_) => {}
    }
}

/// Every entity's physical state is finite and its pitch within ±`MAX_PITCH`.
pub fn check_world(world: &World) {
    for e in world.scene().iter() {
        let Some(p) = &e.physics else { continue };
        assert!(
            p.position().is_finite() && p.velocity().is_finite(),
            "tick {}: entity {} '{}' has position {} velocity {}",
            world.tick(),
            e.id,
            e.name,
            p.position(),
            p.velocity()
        );
        assert!(
            p.yaw.is_finite() && p.pitch.is_finite() && p.pitch.abs() <= MAX_PITCH + 1e-9,
            "tick {}: entity {} '{}' has yaw {} pitch {}",
            world.tick(),
            e.id,
            e.name,
            p.yaw,
            p.pitch
        );
    }
}

/// The world every input starts from (the arena with its two players), built once per
/// process and per thread, and its state to reset it to: an input pays a state decode, not the
/// map load.
struct Start {
    world: World,
    players: [engine_protocol::EntityId; 2],
    state: Vec<u8>,
}

thread_local! {
    static START: std::cell::RefCell<Option<Start>> = const { std::cell::RefCell::new(None) };
}

pub fn run(data: &[u8]) {
    START.with_borrow_mut(|start| {
        let s = start.get_or_insert_with(|| {
            let mut world =
                World::new(map(), WorldConfig::default()).expect("the default map loads");
            let players = [world.add_player(0), world.add_player(1)];
            let state = world.save_state();
            Start {
                world,
                players,
                state,
            }
        });
        s.world
            .restore_state(&s.state)
            .expect("the start state restores");
        run_on(&mut s.world, s.players, data);
    });
}

/// One input on `world`, as it stands after the two players joined.
fn run_on(world: &mut World, players: [engine_protocol::EntityId; 2], data: &[u8]) {
    let tick_rate = world.config.tick_rate;
    let mut validators = [0, 1].map(|_| InputValidator::new(InputLimits::new(tick_rate)));
    let mut now = Duration::from_secs(1);
    let mut ticks = 0;
    let mut inputs = Vec::new();
    let step = |world: &mut World, inputs: &[Input]| {
        world.step(world.tick() + 1, inputs);
        check_world(world);
    };
    for record in Records::new(data) {
        match record.tag % 5 {
            tag @ (0 | 1) => {
                let Ok(d) = ClientDatagram::decode(record.bytes) else {
                    continue;
                };
                if d.verify(Phase::InGame).is_err() {
                    continue;
                }
                if let ClientDatagram::Input(packet) = d {
                    validators[usize::from(tag)].handle_packet(now, &packet);
                }
            }
            2 => now += Duration::from_millis(millis(record.bytes)),
            3 | 4 if ticks >= MAX_TICKS => {}
            3 => {
                inputs.clear();
                for (client, v) in validators.iter_mut().enumerate() {
                    v.drain(|_, command| {
                        check_command(&command);
                        inputs.push(Input {
                            client: client as u32,
                            entity: players[client],
                            command,
                        });
                    });
                }
                step(world, &inputs);
                ticks += 1;
            }
            _ => {
                let Ok((raw, _)) = postcard::take_from_bytes::<Vec<Input>>(record.bytes) else {
                    continue;
                };
                step(world, &raw);
                ticks += 1;
            }
        }
    }
}
