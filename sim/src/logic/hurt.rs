//! Hurt volume (`trigger_hurt`): every living body inside takes `damage_per_s` while it stays,
//! or dies at once when the volume kills (a pit, lava). Deaths it causes are the hazard's, and no
//! one is credited with them.

use engine_protocol::EntityId;
use engine_protocol::messages::DeathCause;
use serde::{Deserialize, Serialize};

use super::{Behaviour, Descriptor, Effect, LogicContext};
use crate::command::Command;
use crate::physics_socket::Body;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HurtLogic {
    pub damage_per_s: f32,
    pub kill: bool,
}

impl Behaviour for HurtLogic {
    const DESCRIPTOR: Descriptor = Descriptor {
        name: "hurt",
        replicated: None,
        model: None,
        character: false,
        updates: false,
        local: false,
        usable: false,
    };

    fn touch(&mut self, _entered: &[EntityId], ctx: &mut LogicContext<'_>) {
        let Some(Body::Trigger { inside, .. }) = ctx.physics.as_deref().map(|p| &p.body) else {
            return;
        };
        let amount = self.damage_per_s * ctx.dt as f32;
        for &target in inside {
            if self.kill {
                ctx.effects.push(Effect::Command {
                    target,
                    command: Command::Kill {
                        cause: DeathCause::Hazard,
                    },
                });
            } else if amount > 0.0 {
                ctx.effects.push(Effect::Damage {
                    target,
                    amount,
                    source: Some(ctx.me),
                });
            }
        }
    }
}
