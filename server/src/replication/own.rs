//! The player's own movement state for its client's prediction (`OwnState`, protocol 4): the
//! character, the held intent, the weapon's gate and the movers near it, exactly as the world
//! has them after a tick, with where the player's input queue stands.
//!
//! Deterministic, no I/O; the host sends one with every snapshot.

use engine_protocol::EntityId;
use engine_protocol::messages::{MAX_OWN_MOVERS, MoverSync, OwnState};
use engine_sim::logic::LogicSocket;
use engine_sim::physics::collision_scene::Obstacle;
use engine_sim::physics_socket::Body;
use engine_sim::world::World;

/// Movers further than this from the player are left out: within the second a prediction
/// spans, a running player cannot reach them.
const MOVER_REACH: f64 = 16.0;

/// Where the player's input queue stands (from the server's input validator).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InputPosition {
    pub last_applied: Option<u32>,
    pub age: u16,
    pub backlog: u16,
    pub starved: u32,
}

/// The world's movers as `OwnState` describes them, with their world bounds: gathered once per
/// snapshot tick and shared by every client's own state.
#[derive(Debug, Default)]
pub struct MoverTable {
    movers: Vec<(engine_sim::physics::volumes::Aabb, MoverSync)>,
}

impl MoverTable {
    pub fn gather(&mut self, world: &World) {
        self.movers.clear();
        for m in world.scene().iter() {
            if let (Some(Body::Mover { shape }), Some(LogicSocket::Elevator(l))) =
                (m.physics.as_ref().map(|p| &p.body), &m.logic)
            {
                self.movers.push((
                    shape.world_bounds(),
                    MoverSync {
                        id: shape.id,
                        offset: shape.offset.to_array(),
                        velocity: shape.velocity.to_array(),
                        phase: l.state,
                        floor: l.floor as u32,
                        target: l.target.map(|t| t as u32),
                        until: l.until.min(u32::MAX as u64) as u32,
                    },
                ));
            }
        }
    }

    /// The nearest movers within reach of `at` (at most `MAX_OWN_MOVERS`), by id.
    fn near(&self, at: glam::DVec3) -> Vec<MoverSync> {
        let mut near: Vec<(f64, MoverSync)> = self
            .movers
            .iter()
            .filter_map(|(b, m)| {
                let gap = (b.min - at).max(at - b.max).max(glam::DVec3::ZERO).length();
                (gap <= MOVER_REACH).then_some((gap, *m))
            })
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.id.cmp(&b.1.id)));
        near.truncate(MAX_OWN_MOVERS);
        let mut near: Vec<MoverSync> = near.into_iter().map(|(_, m)| m).collect();
        near.sort_by_key(|m| m.id);
        near
    }
}

/// The own state of `player` after the world's last tick (`movers` gathered from the same
/// world); `None` if it is not a player with a character body.
pub fn own_state(
    world: &World,
    movers: &MoverTable,
    player: EntityId,
    input: InputPosition,
) -> Option<OwnState> {
    let scene = world.scene();
    let e = scene.get(player)?;
    let Some(LogicSocket::Player(logic)) = &e.logic else {
        return None;
    };
    let phys = e.physics.as_ref()?;
    let Body::Character { state, .. } = &phys.body else {
        return None;
    };
    let (ammo, next_fire_tick, cooldown) = logic
        .weapon
        .and_then(|w| scene.get(w))
        .and_then(|w| match &w.logic {
            Some(LogicSocket::Weapon(w)) => Some((w.ammo, w.next_fire_tick, w.cooldown_ticks)),
            _ => None,
        })
        .unwrap_or((0, 0, 0));
    let movers = movers.near(state.position);
    Some(OwnState {
        tick: world.tick() as u32,
        entity: player,
        last_input: input.last_applied,
        input_age: input.age,
        input_backlog: input.backlog,
        input_starved: input.starved,
        alive: logic.vitals.alive,
        position: state.position.to_array(),
        velocity: state.velocity.to_array(),
        grounded: state.grounded,
        ground: state.ground.map(Obstacle::contact),
        yaw: phys.yaw,
        pitch: phys.pitch,
        forward: logic.intent.forward,
        strafe: logic.intent.strafe,
        run: logic.intent.run,
        ammo,
        next_fire_tick: next_fire_tick.min(u32::MAX as u64) as u32,
        fire_cooldown: cooldown.min(u32::MAX as u64) as u32,
        movers,
    })
}
