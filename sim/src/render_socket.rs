//! The render socket on the server: a descriptor of what clients should draw for an entity. It is
//! replicated, never drawn here.

use serde::{Deserialize, Serialize};

/// Models the client knows how to draw (`assets/models/*.glb`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum ModelId {
    Player,
    Soldier,
    Projectile,
    ElevatorPlatform,
}

/// Keyframe animation the client should play.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Animation {
    Idle,
    Walk,
    Run,
    Jump,
    Fire,
    Die,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RenderSocket {
    pub model: ModelId,
    /// Material variant (team colour, damaged state).
    pub material: u16,
    pub animation: Animation,
    /// Tick the current animation started on, so clients can phase it.
    pub animation_start: u64,
}

impl RenderSocket {
    pub fn new(model: ModelId) -> Self {
        Self {
            model,
            material: 0,
            animation: Animation::Idle,
            animation_start: 0,
        }
    }

    /// Switches animation, remembering when it started; no change if it is already playing.
    pub fn play(&mut self, animation: Animation, tick: u64) {
        if self.animation != animation {
            self.animation = animation;
            self.animation_start = tick;
        }
    }
}
