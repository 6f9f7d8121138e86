//! Projectile logic: who fired it, what it does where it lands, and how long it may fly. Its
//! motion is swept by the physics module (so it cannot tunnel); an impact or the end of its life
//! asks the world to explode it.

use engine_protocol::EntityId;
use serde::{Deserialize, Serialize};

use super::{Effect, LogicContext, Query, Value};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProjectileLogic {
    pub owner: Option<EntityId>,
    pub damage: f32,
    /// Explosion radius (metres); damage falls off linearly to zero at the edge.
    pub radius: f64,
    pub expires_at: u64,
}

impl ProjectileLogic {
    pub fn get_value(&self, q: Query) -> Value {
        match q {
            Query::Damage => Value::Float(self.damage as f64),
            _ => Value::None,
        }
    }

    pub fn update(&mut self, ctx: &mut LogicContext<'_>) {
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
