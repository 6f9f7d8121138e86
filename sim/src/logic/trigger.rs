//! Trigger logic: who is inside the volume (kept by the physics module), and what entering it does
//! (call an elevator to a floor).

use engine_protocol::EntityId;
use serde::{Deserialize, Serialize};

use super::{Behaviour, Descriptor};
use crate::command::Command;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TriggerLogic {
    /// Entity to command when something enters.
    pub target: Option<EntityId>,
    /// Command sent to `target` on entry.
    pub on_enter: Option<Command>,
    /// Entities inside, ascending.
    pub inside: Vec<EntityId>,
}

impl Behaviour for TriggerLogic {
    const DESCRIPTOR: Descriptor = Descriptor {
        name: "trigger",
        replicated: None,
        model: None,
        character: false,
        updates: false,
        usable: true,
    };
}
