//! Weapon logic: ammunition, rate of fire and what a shot is (hitscan or a projectile). The shot
//! itself is resolved by the world (`World::fire`), which can see every entity.

use engine_protocol::EntityId;
use serde::{Deserialize, Serialize};

use super::{Behaviour, Descriptor, Query, Value};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum WeaponKind {
    /// Instant shot: the nearest hit over the world and every entity volume.
    Hitscan { damage: f32, range: f64 },
    /// Spawns a projectile that deals `damage` within `radius` where it hits.
    Launcher {
        speed: f64,
        damage: f32,
        radius: f64,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WeaponLogic {
    pub kind: WeaponKind,
    pub ammo: u32,
    pub max_ammo: u32,
    pub cooldown_ticks: u64,
    pub next_fire_tick: u64,
    pub owner: Option<EntityId>,
}

impl WeaponLogic {
    pub fn new(kind: WeaponKind, ammo: u32, cooldown_ticks: u64) -> Self {
        Self {
            kind,
            ammo,
            max_ammo: ammo,
            cooldown_ticks,
            next_fire_tick: 0,
            owner: None,
        }
    }

    /// Whether it has a round and is not cooling down on `tick`.
    pub fn can_fire(&self, tick: u64) -> bool {
        self.ammo > 0 && tick >= self.next_fire_tick
    }

    /// Takes one round if the weapon can fire on `tick`.
    pub fn try_fire(&mut self, tick: u64) -> bool {
        if !self.can_fire(tick) {
            return false;
        }
        self.ammo -= 1;
        self.next_fire_tick = tick + self.cooldown_ticks;
        true
    }

    /// Adds up to `rounds`, never past `max_ammo`; returns how many it added.
    pub fn give(&mut self, rounds: u32) -> u32 {
        let added = rounds.min(self.max_ammo.saturating_sub(self.ammo));
        self.ammo += added;
        added
    }

    pub fn refill(&mut self) {
        self.ammo = self.max_ammo;
        self.next_fire_tick = 0;
    }
}

impl Behaviour for WeaponLogic {
    const DESCRIPTOR: Descriptor = Descriptor {
        name: "weapon",
        replicated: None,
        model: None,
        character: false,
        updates: false,
        local: false,
        usable: false,
    };

    fn get_value(&self, q: Query, _index: usize) -> Value {
        match q {
            Query::Ammo => Value::Int(self.ammo as i64),
            Query::MaxAmmo => Value::Int(self.max_ammo as i64),
            Query::Damage => Value::Float(match self.kind {
                WeaponKind::Hitscan { damage, .. } | WeaponKind::Launcher { damage, .. } => {
                    damage as f64
                }
            }),
            _ => Value::None,
        }
    }

    fn set_value(&mut self, q: Query, v: Value, _index: usize) -> bool {
        match (q, v.as_f64()) {
            (Query::Ammo, Some(a)) if a >= 0.0 && a.is_finite() => {
                self.ammo = (a as u32).min(self.max_ammo);
                true
            }
            _ => false,
        }
    }
}
