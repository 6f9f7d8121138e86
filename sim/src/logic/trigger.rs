//! Trigger logic: what entering the volume does (call an elevator to a floor); who is inside is
//! the volume's (`Body::Trigger`, kept by the physics module).

use engine_protocol::EntityId;
use serde::{Deserialize, Serialize};

use super::{Behaviour, Descriptor, Effect, LogicContext};
use crate::command::Command;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TriggerLogic {
    /// Entity to command when something enters.
    pub target: Option<EntityId>,
    /// Command sent to `target` on entry.
    pub on_enter: Option<Command>,
}

impl Behaviour for TriggerLogic {
    const DESCRIPTOR: Descriptor = Descriptor {
        name: "trigger",
        replicated: None,
        model: None,
        character: false,
        updates: false,
        local: false,
        usable: true,
    };

    fn touch(&mut self, entered: &[EntityId], ctx: &mut LogicContext<'_>) {
        if let (Some(target), Some(command)) = (self.target, self.on_enter) {
            for _ in entered {
                ctx.effects.push(Effect::Command { target, command });
            }
        }
    }
}
