//! Projectile logic: who fired it, what it does where it lands, and how long it may fly. Its
//! motion is swept by the physics module (so it cannot tunnel); an impact or the end of its life
//! asks the world to explode it.

use engine_protocol::EntityId;
use engine_protocol::messages::{EntityKind, ModelKind};
use serde::{Deserialize, Serialize};

use super::{Behaviour, Descriptor, Effect, LocalContext, Query, Value};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProjectileLogic {
    pub owner: Option<EntityId>,
    pub damage: f32,
    /// Explosion radius (metres); damage falls off linearly to zero at the edge.
    pub radius: f64,
    pub expires_at: u64,
}

impl Behaviour for ProjectileLogic {
    const DESCRIPTOR: Descriptor = Descriptor {
        name: "projectile",
        replicated: Some(EntityKind::Projectile),
        model: Some(ModelKind::Projectile),
        character: false,
        updates: true,
        local: true,
        usable: false,
    };

    fn get_value(&self, q: Query, _index: usize) -> Value {
        match q {
            Query::Damage => Value::Float(self.damage as f64),
            _ => Value::None,
        }
    }

    fn update_local(&mut self, ctx: &mut LocalContext<'_>) {
        if ctx.tick >= self.expires_at {
            let point = ctx
                .physics
                .as_deref()
                .map(|p| p.position())
                .unwrap_or_default();
            ctx.effects.push(Effect::Explode {
                projectile: ctx.me,
                point,
            });
        }
    }
}
