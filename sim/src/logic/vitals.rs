//! Health, armour, death and the respawn timer shared by everything that can be killed
//! (players and soldiers).

use engine_protocol::EntityId;
use engine_protocol::messages::{AnimationKind, DeathCause};
use serde::{Deserialize, Serialize};

use super::{LogicContext, Query, Value};
use crate::events::Event;
use crate::physics_socket::PhysicsCommand;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Vitals {
    pub health: f32,
    pub max_health: f32,
    /// Armour takes [`ARMOUR_ABSORBS`] of each hit while it lasts; none after a respawn.
    pub armour: f32,
    pub max_armour: f32,
    pub alive: bool,
    /// Tick at which a dead body may come back.
    pub respawn_at: Option<u64>,
    pub respawn_delay_ticks: u64,
}

/// The share of a hit armour takes (Quake III's two thirds).
pub const ARMOUR_ABSORBS: f32 = 2.0 / 3.0;

impl Vitals {
    /// Full health, no armour (up to `max_health` of it can be picked up).
    pub fn new(max_health: f32, respawn_delay_ticks: u64) -> Self {
        Self {
            health: max_health,
            max_health,
            armour: 0.0,
            max_armour: max_health,
            alive: true,
            respawn_at: None,
            respawn_delay_ticks,
        }
    }

    /// `Query::Health`, `MaxHealth`, `Armour`, `MaxArmour` and `Alive`; `Value::None` for
    /// anything else.
    pub fn get_value(&self, q: Query) -> Value {
        match q {
            Query::Health => Value::Float(self.health as f64),
            Query::MaxHealth => Value::Float(self.max_health as f64),
            Query::Armour => Value::Float(self.armour as f64),
            Query::MaxArmour => Value::Float(self.max_armour as f64),
            Query::Alive => Value::Bool(self.alive),
            _ => Value::None,
        }
    }

    /// Sets `Query::Health` (clamped to `[0, max_health]`); false for anything else.
    pub fn set_value(&mut self, q: Query, v: Value) -> bool {
        match (q, v.as_f64()) {
            (Query::Health, Some(h)) if h.is_finite() => {
                self.health = (h as f32).clamp(0.0, self.max_health);
                true
            }
            (Query::Armour, Some(a)) if a.is_finite() => {
                self.armour = (a as f32).clamp(0.0, self.max_armour);
                true
            }
            _ => false,
        }
    }

    /// Applies damage (ignored when dead or not a positive finite amount), reporting it: armour
    /// takes its share while it lasts, health the rest. A lethal hit kills, schedules the
    /// respawn and plays the death animation; damage from a hazard (a hurt volume) is a death
    /// of the hazard, which no one is credited with. Returns whether it killed.
    pub fn take_damage(
        &mut self,
        amount: f32,
        source: Option<EntityId>,
        ctx: &mut LogicContext<'_>,
    ) -> bool {
        if !(self.alive && amount.is_finite() && amount > 0.0) {
            return false;
        }
        let absorbed = (amount * ARMOUR_ABSORBS).min(self.armour).max(0.0);
        self.armour -= absorbed;
        self.health = (self.health - (amount - absorbed)).max(0.0);
        ctx.events.push(Event::Damaged {
            target: ctx.me,
            amount,
            source,
            health: self.health,
        });
        if self.health > 0.0 {
            return false;
        }
        let hazard = source
            .and_then(|s| ctx.scene.logic(s))
            .is_some_and(|l| l.entity_type() == super::EntityType::Hurt);
        if hazard {
            self.die(None, DeathCause::Hazard, ctx);
        } else {
            self.die(source, DeathCause::Damage, ctx);
        }
        true
    }

    /// Dies at once for `cause`, whatever the health (ignored when already dead). Returns
    /// whether it killed.
    pub fn kill(&mut self, cause: DeathCause, ctx: &mut LogicContext<'_>) -> bool {
        if !self.alive {
            return false;
        }
        self.health = 0.0;
        self.die(None, cause, ctx);
        true
    }

    /// The death itself: schedules the respawn, reports it and plays the death animation.
    fn die(&mut self, killer: Option<EntityId>, cause: DeathCause, ctx: &mut LogicContext<'_>) {
        self.alive = false;
        self.respawn_at = Some(ctx.tick + self.respawn_delay_ticks);
        ctx.events.push(Event::Died {
            victim: ctx.me,
            killer,
            cause,
        });
        if let Some(r) = ctx.render.as_deref_mut() {
            r.play(AnimationKind::Die, ctx.tick);
        }
    }

    /// The tick of a dead body: it stops walking and asks to respawn once the delay has passed.
    /// Returns whether the body is dead (the caller's update then has nothing else to do).
    pub fn dead_update(&self, ctx: &mut super::LocalContext<'_>) -> bool {
        if self.alive {
            return false;
        }
        if self.respawn_due(ctx.tick) {
            ctx.effects.push(super::Effect::Respawn { entity: ctx.me });
        }
        if let Some(p) = ctx.physics.as_deref_mut() {
            p.action(PhysicsCommand::SetHorizontalVelocity(glam::DVec3::ZERO));
        }
        true
    }

    /// Dead, and the respawn delay has passed.
    pub fn respawn_due(&self, tick: u64) -> bool {
        !self.alive && self.respawn_at.is_some_and(|t| tick >= t)
    }

    /// What `amount` of `item` would add: health and armour up to their maxima (nothing when
    /// dead). Ammunition is the weapon's.
    pub fn room_for(&self, item: engine_content::PickupItem) -> f32 {
        use engine_content::PickupItem;
        if !self.alive {
            return 0.0;
        }
        match item {
            PickupItem::Health => (self.max_health - self.health).max(0.0),
            PickupItem::Armour => (self.max_armour - self.armour).max(0.0),
            PickupItem::Ammo => 0.0,
        }
    }

    /// Adds health or armour, up to the maximum; returns what it added.
    pub fn give(&mut self, item: engine_content::PickupItem, amount: f32) -> f32 {
        let added = self.room_for(item).min(amount.max(0.0));
        match item {
            engine_content::PickupItem::Health => self.health += added,
            engine_content::PickupItem::Armour => self.armour += added,
            engine_content::PickupItem::Ammo => return 0.0,
        }
        added
    }

    /// Back to full health, without armour.
    pub fn revive(&mut self) {
        self.alive = true;
        self.health = self.max_health;
        self.armour = 0.0;
        self.respawn_at = None;
    }
}
