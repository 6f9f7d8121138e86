//! The render socket on the server: a descriptor of what clients should draw for an entity. It is
//! replicated, never drawn here, so it speaks the wire's model and animation kinds
//! (`assets/models/*.glb`; the animation order is the snapshot's `animation` index).

use engine_protocol::messages::{AnimationKind, ModelKind};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenderSocket {
    pub model: ModelKind,
    /// Material variant (team colour, damaged state).
    pub material: u16,
    pub animation: AnimationKind,
    /// Tick the current animation started on, so clients can phase it.
    pub animation_start: u64,
}

impl RenderSocket {
    pub fn new(model: ModelKind) -> Self {
        Self {
            model,
            material: 0,
            animation: AnimationKind::Idle,
            animation_start: 0,
        }
    }

    /// Switches animation, remembering when it started; no change if it is already playing.
    pub fn play(&mut self, animation: AnimationKind, tick: u64) {
        if self.animation != animation {
            self.animation = animation;
            self.animation_start = tick;
        }
    }
}
