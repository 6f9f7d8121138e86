//! Player logic: health, death and respawn, and turning movement intent into velocity (ground
//! acceleration with friction, limited air control, jump impulse), look, fire and use.

use engine_protocol::EntityId;
use engine_protocol::messages::{AnimationKind, EntityKind, ModelKind};
use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::{Behaviour, Descriptor, Effect, LocalContext, LogicContext, Query, Value, Vitals};
use crate::command::{Command, ViewTime};
use crate::movement::{self, MoveIntent, MoveTuning};
use crate::physics_socket::Body;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlayerLogic {
    pub vitals: Vitals,
    pub frags: u32,
    pub deaths: u32,
    /// The held movement intent (the last `Move`).
    pub intent: MoveIntent,
    pub jump_queued: bool,
    pub fire_queued: bool,
    pub use_queued: bool,
    pub weapon: Option<EntityId>,
    pub tuning: MoveTuning,
    /// The render time of the frame being applied (lag compensation of this tick's shot).
    pub view: Option<ViewTime>,
}

impl PlayerLogic {
    pub fn new(respawn_delay_ticks: u64) -> Self {
        Self {
            vitals: Vitals::new(100.0, respawn_delay_ticks),
            frags: 0,
            deaths: 0,
            intent: MoveIntent::default(),
            jump_queued: false,
            fire_queued: false,
            use_queued: false,
            weapon: None,
            tuning: MoveTuning::default(),
            view: None,
        }
    }

    /// Applies damage; a lethal hit kills and counts the death.
    pub fn take_damage(
        &mut self,
        amount: f32,
        source: Option<EntityId>,
        ctx: &mut LogicContext<'_>,
    ) {
        if self.vitals.take_damage(amount, source, ctx) {
            self.deaths += 1;
        }
    }
}

impl Behaviour for PlayerLogic {
    const DESCRIPTOR: Descriptor = Descriptor {
        name: "player",
        replicated: Some(EntityKind::Player),
        model: Some(ModelKind::Player),
        character: true,
        updates: true,
        local: true,
        usable: false,
    };

    fn get_value(&self, q: Query, _index: usize) -> Value {
        match q {
            Query::Frags => Value::Int(self.frags as i64),
            Query::Deaths => Value::Int(self.deaths as i64),
            _ => self.vitals.get_value(q),
        }
    }

    fn set_value(&mut self, q: Query, v: Value, _index: usize) -> bool {
        match (q, v.as_f64()) {
            (Query::Frags, Some(f)) if f >= 0.0 && f.is_finite() => {
                self.frags = f as u32;
                true
            }
            _ => self.vitals.set_value(q, v),
        }
    }

    fn action(&mut self, command: Command, ctx: &mut LogicContext<'_>) -> bool {
        if let Some(taken) = self.action_local(command, &mut ctx.local()) {
            return taken;
        }
        match command {
            Command::Damage { amount, source } => self.take_damage(amount, source, ctx),
            Command::Kill { cause } => {
                if self.vitals.kill(cause, ctx) {
                    self.deaths += 1;
                }
            }
            _ => return false,
        }
        true
    }

    /// Everything a client sends, on the player's own sockets; the world's damage and kills
    /// need the whole context.
    fn action_local(&mut self, command: Command, ctx: &mut LocalContext<'_>) -> Option<bool> {
        match command {
            Command::Move {
                forward,
                strafe,
                run,
            } => self.intent.apply(forward, strafe, run),
            Command::Look { yaw, pitch } => {
                if let Some(p) = ctx.physics.as_deref_mut() {
                    p.set_angle(yaw as f64, pitch as f64);
                }
            }
            Command::Jump => self.jump_queued = true,
            Command::Fire => self.fire_queued = true,
            Command::Use => self.use_queued = true,
            Command::Respawn => {
                if !self.vitals.alive && self.vitals.respawn_at.is_none_or(|t| ctx.tick >= t) {
                    ctx.effects.push(Effect::Respawn { entity: ctx.me });
                }
            }
            Command::View(v) => self.view = Some(v),
            Command::Call { .. } => return Some(false),
            Command::Damage { .. } | Command::Kill { .. } => return None,
        }
        Some(true)
    }

    fn update_local(&mut self, ctx: &mut LocalContext<'_>) {
        let (jump, fire, use_, view) = (
            std::mem::take(&mut self.jump_queued),
            std::mem::take(&mut self.fire_queued),
            std::mem::take(&mut self.use_queued),
            self.view.take(),
        );
        if self.vitals.dead_update(ctx) {
            return;
        }
        let Some(phys) = ctx.physics.as_deref_mut() else {
            return;
        };
        let yaw = phys.yaw;
        let Body::Character { state, .. } = &mut phys.body else {
            return;
        };
        let intent = self.intent;
        let steer = movement::steer(state, yaw, &intent, jump, &self.tuning, ctx.dt);
        let h = steer.horizontal;
        // Where a shot leaves from and goes (only worked out when there is one).
        let aim = fire.then(|| {
            (
                phys.position() + DVec3::new(0.0, 0.7, 0.0),
                phys.look_direction(),
            )
        });
        if let Some(r) = ctx.render.as_deref_mut() {
            let anim = if steer.jumped {
                AnimationKind::Jump
            } else if fire {
                AnimationKind::Fire
            } else if h.length() > self.tuning.walk_speed + 0.5 {
                AnimationKind::Run
            } else if h.length() > 0.3 {
                AnimationKind::Walk
            } else {
                AnimationKind::Idle
            };
            r.play(anim, ctx.tick);
        }
        if let Some((origin, direction)) = aim
            && let Some(weapon) = self.weapon
        {
            ctx.effects.push(Effect::Fire {
                weapon,
                shooter: ctx.me,
                origin,
                direction,
                view,
            });
        }
        if use_ {
            ctx.effects.push(Effect::Use { user: ctx.me });
        }
    }
}
