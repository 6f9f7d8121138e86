//! The render socket's keyframe animation (thesis §4: a jump asks the render socket for the
//! jump animation): a model's [`Rig`] turns the replicated animation of an entity — its
//! `AnimationKind` and the tick it started on — into the joint palette the skinned passes
//! draw with.
//!
//! The pose is a function of the tick alone, so every client (and a demo) shows the same pose at
//! the same tick: the clip named after the kind (`idle`, `walk`, `run`, `jump`, `fire`, `die`)
//! sampled at `(tick − start) / tick_rate` seconds, looping for idle, walk and run and held at
//! its end otherwise. For [`BLEND_SECONDS`] after a change the previous animation (sampled at its
//! own time) is blended into the new one, so a change never snaps. A kind the model has no clip
//! for plays `idle`, or the rest pose without one.

use engine_protocol::messages::AnimationKind;
use glam::Mat4;

use super::SceneAnimation;
use engine_content::gltf_reader::animation::{Clip, Trs, blend};

/// How long a change of animation is blended over (seconds).
pub const BLEND_SECONDS: f32 = 0.15;

/// The animation an entity plays: its kind (the wire index) and start tick, and the one before
/// it, which is blended out after a change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Playing {
    pub kind: u8,
    pub start: u32,
    pub previous: Option<(u8, u32)>,
}

impl Playing {
    pub fn new(kind: u8, start: u32) -> Self {
        Self {
            kind,
            start,
            previous: None,
        }
    }

    /// Follows the entity's replicated animation: a new kind or start tick makes the current
    /// one the previous.
    pub fn follow(&mut self, kind: u8, start: u32) {
        if (kind, start) != (self.kind, self.start) {
            self.previous = Some((self.kind, self.start));
            self.kind = kind;
            self.start = start;
        }
    }
}

/// A skinned model's hierarchy, skins and clips, with the clip each animation kind plays.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    animation: SceneAnimation,
    /// Clip index per `AnimationKind` index 0..=5 (idle … die).
    clips: [Option<usize>; 6],
    palette_len: usize,
}

const CLIP_NAMES: [&str; 6] = ["idle", "walk", "run", "jump", "fire", "die"];

fn looping(kind: u8) -> bool {
    matches!(
        AnimationKind::from_index(kind),
        Some(AnimationKind::Idle | AnimationKind::Walk | AnimationKind::Run) | None
    )
}

impl Rig {
    /// The rig of a model with at least one skin; `None` for a rigid model.
    pub fn new(animation: SceneAnimation) -> Option<Self> {
        let palette_len: usize = animation.skins.iter().map(|s| s.joints.len()).sum();
        if palette_len == 0 {
            return None;
        }
        let clips = CLIP_NAMES.map(|name| animation.clips.iter().position(|c| c.name == name));
        Some(Self {
            animation,
            clips,
            palette_len,
        })
    }

    /// Joint matrices per palette (every skin's joints, skin after skin).
    pub fn palette_len(&self) -> usize {
        self.palette_len
    }

    /// The clip animation `kind` plays: its own, else idle's.
    fn clip(&self, kind: u8) -> Option<&Clip> {
        let own = self.clips.get(usize::from(kind)).copied().flatten();
        own.or(self.clips[0]).map(|i| &self.animation.clips[i])
    }

    /// The pose of `kind` started at tick `start`, seen at `tick`.
    fn pose(&self, kind: u8, start: u32, tick: f64, tick_rate: f64) -> Vec<Trs> {
        let clip = self.clip(kind);
        let mut t = ((tick - f64::from(start)) / tick_rate.max(1.0)).max(0.0) as f32;
        if let Some(c) = clip
            && looping(kind)
            && c.duration > 0.0
        {
            t %= c.duration;
        }
        self.animation.skeleton.pose(clip, t)
    }

    /// Appends `playing`'s palette at `tick` (fractional, the tick being drawn) to `out`:
    /// [`Rig::palette_len`] matrices.
    pub fn palette(&self, playing: &Playing, tick: f64, tick_rate: f64, out: &mut Vec<Mat4>) {
        let mut pose = self.pose(playing.kind, playing.start, tick, tick_rate);
        let since = ((tick - f64::from(playing.start)) / tick_rate.max(1.0)) as f32;
        if let Some((kind, start)) = playing.previous
            && since < BLEND_SECONDS
        {
            let before = self.pose(kind, start, tick, tick_rate);
            pose = blend(&before, &pose, since.max(0.0) / BLEND_SECONDS);
        }
        let sk = &self.animation.skeleton;
        for skin in &self.animation.skins {
            out.extend(sk.joint_matrices(skin, &pose));
        }
    }
}
