//! The camera of someone watching rather than playing: demo playback and live spectators share
//! it. It follows any player (behind and above the body, looking where it looks) or flies
//! freely (W A S D, E / Q up and down, the mouse to look). Pure: entities and time passed in.

use engine_protocol::EntityId;
use engine_protocol::messages::EntityKind;
use glam::Vec3;

use super::input::yaw_of;
use super::world::EYE_HEIGHT;
use crate::net::InterpolatedEntity;
use crate::render::Camera;

/// Behind and above a followed body (metres).
const FOLLOW_BACK: f32 = 4.5;
const FOLLOW_UP: f32 = 1.6;
/// Free-fly speed (m/s).
const FLY_SPEED: f32 = 8.0;

/// Where the camera is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CameraMode {
    /// Behind the entity, looking where it looks.
    Follow(EntityId),
    /// Flying freely.
    Free {
        position: Vec3,
        yaw: f32,
        pitch: f32,
    },
}

/// Keys held for free flight.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FlyKeys {
    pub forward: bool,
    pub back: bool,
    pub left: bool,
    pub right: bool,
    pub up: bool,
    pub down: bool,
}

/// A watcher's camera.
#[derive(Debug, Clone, PartialEq)]
pub struct WatchCamera {
    pub mode: CameraMode,
    pub fly: FlyKeys,
    /// The camera of the last frame (free flight starts there; a followed body that is gone
    /// holds it).
    last: Camera,
}

impl Default for WatchCamera {
    fn default() -> Self {
        let start = Camera::new(Vec3::new(0.0, 10.0, -20.0), 0.0, -0.3);
        Self {
            mode: CameraMode::Free {
                position: start.position,
                yaw: start.yaw,
                pitch: start.pitch,
            },
            fly: FlyKeys::default(),
            last: start,
        }
    }
}

/// Players, then soldiers, of `known` (id, kind), in id order.
pub fn watchable(known: impl Iterator<Item = (EntityId, EntityKind)> + Clone) -> Vec<EntityId> {
    let of = |k: EntityKind| {
        known
            .clone()
            .filter(move |(_, kind)| *kind == k)
            .map(|(id, _)| id)
    };
    of(EntityKind::Player)
        .chain(of(EntityKind::Soldier))
        .collect()
}

impl WatchCamera {
    /// Follows `target` when there is one (a marked body, else the first player).
    pub fn follow(&mut self, target: Option<EntityId>) {
        if let Some(t) = target {
            self.mode = CameraMode::Follow(t);
        }
    }

    /// The entity followed, if any.
    pub fn followed(&self) -> Option<EntityId> {
        match self.mode {
            CameraMode::Follow(id) => Some(id),
            CameraMode::Free { .. } => None,
        }
    }

    /// Follows the next (`forward`) or previous of `players` after the one followed.
    pub fn cycle(&mut self, players: &[EntityId], forward: bool) {
        let n = players.len();
        if n == 0 {
            return;
        }
        let current = self
            .followed()
            .and_then(|id| players.iter().position(|&p| p == id));
        let next = match (current, forward) {
            (Some(i), true) => (i + 1) % n,
            (Some(i), false) => (i + n - 1) % n,
            (None, true) => 0,
            (None, false) => n - 1,
        };
        self.mode = CameraMode::Follow(players[next]);
    }

    /// Free flight from where the camera is, or back to following (`target`, else the first
    /// of `players`).
    pub fn toggle_free(&mut self, target: Option<EntityId>, players: &[EntityId]) {
        match self.mode {
            CameraMode::Follow(_) => {
                let c = self.last;
                self.mode = CameraMode::Free {
                    position: c.position,
                    yaw: c.yaw,
                    pitch: c.pitch,
                };
            }
            CameraMode::Free { .. } => match target {
                Some(t) => self.mode = CameraMode::Follow(t),
                None => self.cycle(players, true),
            },
        }
    }

    /// Mouse look in free flight (radians).
    pub fn look(&mut self, dyaw: f32, dpitch: f32) {
        if let CameraMode::Free { yaw, pitch, .. } = &mut self.mode {
            *yaw += dyaw;
            *pitch = (*pitch + dpitch).clamp(-1.5, 1.5);
        }
    }

    /// Places the camera freely (a fixed shot).
    pub fn place(&mut self, camera: Camera) {
        self.mode = CameraMode::Free {
            position: camera.position,
            yaw: camera.yaw,
            pitch: camera.pitch,
        };
    }

    /// The camera this frame, `dt` seconds after the last (free flight moves by it).
    pub fn camera(&mut self, entities: &[InterpolatedEntity], dt: f32) -> Camera {
        let c = match &mut self.mode {
            CameraMode::Follow(id) => {
                let id = *id;
                match entities.iter().find(|e| e.id == id) {
                    Some(e) => {
                        let yaw = yaw_of(e.rotation);
                        let back = Vec3::new(yaw.sin(), 0.0, yaw.cos()) * FOLLOW_BACK;
                        let target = e.position + Vec3::Y * EYE_HEIGHT;
                        let eye = target - back + Vec3::Y * FOLLOW_UP;
                        let to = target - eye;
                        let pitch = to.y.atan2(Vec3::new(to.x, 0.0, to.z).length());
                        Camera::new(eye, yaw, pitch)
                    }
                    // Not there (dead, not yet spawned): hold the last view.
                    None => self.last,
                }
            }
            CameraMode::Free {
                position,
                yaw,
                pitch,
            } => {
                let c = Camera::new(*position, *yaw, *pitch);
                let f = c.forward();
                let right = Vec3::new(yaw.cos(), 0.0, -yaw.sin());
                let k = &self.fly;
                let axis = |a: bool, b: bool| f32::from(u8::from(a)) - f32::from(u8::from(b));
                let motion = f * axis(k.forward, k.back)
                    + right * axis(k.right, k.left)
                    + Vec3::Y * axis(k.up, k.down);
                if motion.is_finite() && dt.is_finite() {
                    *position += motion * FLY_SPEED * dt;
                }
                Camera::new(*position, *yaw, *pitch)
            }
        };
        self.last = c;
        c
    }

    /// The camera of the last frame.
    pub fn last(&self) -> Camera {
        self.last
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use engine_protocol::messages::ModelKind;
    use glam::Quat;

    fn body(index: u32, position: Vec3, yaw: f32) -> InterpolatedEntity {
        InterpolatedEntity {
            id: EntityId::new(index, 0),
            kind: EntityKind::Player,
            model: ModelKind::Player,
            position,
            rotation: Quat::from_rotation_y(yaw),
            velocity: Vec3::ZERO,
            animation: 0,
            animation_start: 0,
            extrapolating: false,
            stale: false,
        }
    }

    #[test]
    fn following_looks_at_the_body_from_behind_and_holds_when_it_is_gone() {
        let mut w = WatchCamera::default();
        let b = body(3, Vec3::new(10.0, 1.0, 5.0), 0.0);
        w.follow(Some(b.id));
        let c = w.camera(&[b], 0.016);
        // Yaw 0 looks along +Z: behind is -Z, above the eyes.
        assert!(c.position.z < 5.0 && c.position.y > 1.0 + EYE_HEIGHT);
        let to = (b.position + Vec3::Y * EYE_HEIGHT - c.position).normalize();
        assert!(to.dot(c.forward()) > 0.999, "looks at the body");
        assert_eq!(w.camera(&[], 0.016), c, "gone: the view holds");
    }

    #[test]
    fn cycling_visits_every_player_and_free_flight_moves_with_the_keys() {
        let ids: Vec<EntityId> = (0..3).map(|i| EntityId::new(i, 0)).collect();
        let mut w = WatchCamera::default();
        w.cycle(&ids, true);
        assert_eq!(w.followed(), Some(ids[0]));
        w.cycle(&ids, true);
        w.cycle(&ids, true);
        w.cycle(&ids, true);
        assert_eq!(w.followed(), Some(ids[0]), "wraps around");
        w.cycle(&ids, false);
        assert_eq!(w.followed(), Some(ids[2]));
        let _ = w.camera(&[body(2, Vec3::ZERO, 0.0)], 0.0);
        w.toggle_free(None, &ids);
        assert_eq!(w.followed(), None);
        let before = w.camera(&[], 0.0).position;
        w.fly.forward = true;
        let after = w.camera(&[], 0.5).position;
        assert!((after - before).length() > 3.9, "{before} -> {after}");
        w.toggle_free(None, &ids);
        assert_eq!(w.followed(), Some(ids[0]));
        let known = [
            (EntityId::new(5, 0), EntityKind::Soldier),
            (EntityId::new(7, 0), EntityKind::Player),
            (EntityId::new(9, 0), EntityKind::Projectile),
        ];
        assert_eq!(
            watchable(known.iter().copied()),
            vec![EntityId::new(7, 0), EntityId::new(5, 0)]
        );
    }
}
