//! From keys and the mouse to the player's commands. Window events update an [`InputState`]
//! (held actions, presses not yet sent, the look angles); once per input tick
//! [`InputState::commands`] turns it into the `ClientCommand`s of one input frame. Pure: no
//! window and no clock, so the mapping is tested without a display.
//!
//! Conventions: yaw 0 looks along +Z and grows towards +X (the server's heading). The camera is
//! right-handed, so screen-right is `forward × up`, which is the *negative* of the server's
//! strafe axis: `right` sends `strafe = -1`, and moving the mouse right lowers the yaw.

use engine_protocol::messages::ClientCommand;
use winit::event::MouseButton;
use winit::keyboard::KeyCode;

/// What a binding does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Action {
    Forward,
    Back,
    Left,
    Right,
    Jump,
    Run,
    Fire,
    Use,
    Respawn,
}

impl Action {
    pub const ALL: [Self; 9] = [
        Self::Forward,
        Self::Back,
        Self::Left,
        Self::Right,
        Self::Jump,
        Self::Run,
        Self::Fire,
        Self::Use,
        Self::Respawn,
    ];

    /// The key of the action in `client.toml`'s `[keys]`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Forward => "forward",
            Self::Back => "back",
            Self::Left => "left",
            Self::Right => "right",
            Self::Jump => "jump",
            Self::Run => "run",
            Self::Fire => "fire",
            Self::Use => "use",
            Self::Respawn => "respawn",
        }
    }

    fn bit(self) -> u16 {
        1 << (self as u16)
    }
}

/// A physical key or a mouse button.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Binding {
    Key(KeyCode),
    Mouse(MouseButton),
}

/// Which bindings trigger which action.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Bindings {
    map: Vec<(Action, Vec<Binding>)>,
}

impl Default for Bindings {
    fn default() -> Self {
        use Binding::{Key, Mouse};
        Self {
            map: vec![
                (
                    Action::Forward,
                    vec![Key(KeyCode::KeyW), Key(KeyCode::ArrowUp)],
                ),
                (
                    Action::Back,
                    vec![Key(KeyCode::KeyS), Key(KeyCode::ArrowDown)],
                ),
                (
                    Action::Left,
                    vec![Key(KeyCode::KeyA), Key(KeyCode::ArrowLeft)],
                ),
                (
                    Action::Right,
                    vec![Key(KeyCode::KeyD), Key(KeyCode::ArrowRight)],
                ),
                (Action::Jump, vec![Key(KeyCode::Space)]),
                (Action::Run, vec![Key(KeyCode::ShiftLeft)]),
                (Action::Fire, vec![Mouse(MouseButton::Left)]),
                (Action::Use, vec![Key(KeyCode::KeyE)]),
                (Action::Respawn, vec![Key(KeyCode::KeyR)]),
            ],
        }
    }
}

impl Bindings {
    /// Replaces the bindings of `action`.
    pub fn set(&mut self, action: Action, bindings: Vec<Binding>) {
        match self.map.iter_mut().find(|(a, _)| *a == action) {
            Some((_, b)) => *b = bindings,
            None => self.map.push((action, bindings)),
        }
    }

    /// The action a binding triggers.
    pub fn action_of(&self, binding: Binding) -> Option<Action> {
        self.map
            .iter()
            .find(|(_, b)| b.contains(&binding))
            .map(|(a, _)| *a)
    }

    /// The bindings of `action`.
    pub fn of(&self, action: Action) -> &[Binding] {
        self.map
            .iter()
            .find(|(a, _)| *a == action)
            .map_or(&[], |(_, b)| b.as_slice())
    }

    /// A binding used by two actions, if any.
    pub fn conflict(&self) -> Option<(Binding, Action, Action)> {
        for (i, (a, bs)) in self.map.iter().enumerate() {
            for (b, others) in &self.map[i + 1..] {
                if let Some(x) = bs.iter().find(|x| others.contains(x)) {
                    return Some((*x, *a, *b));
                }
            }
        }
        None
    }
}

/// Highest look pitch (the server clamps to the same 89°).
pub const MAX_PITCH: f32 = 89.0 * std::f32::consts::PI / 180.0;

/// The input of the local player between two input frames.
#[derive(Debug, Clone, PartialEq)]
pub struct InputState {
    pub bindings: Bindings,
    /// Radians per pixel.
    sensitivity: f32,
    invert_y: bool,
    held: u16,
    /// Pressed since the last input frame (so a tap between two frames is not lost).
    pressed: u16,
    pub yaw: f32,
    pub pitch: f32,
}

impl InputState {
    /// `sensitivity_deg` is degrees per pixel.
    pub fn new(bindings: Bindings, sensitivity_deg: f32, invert_y: bool) -> Self {
        Self {
            bindings,
            sensitivity: sensitivity_deg.to_radians(),
            invert_y,
            held: 0,
            pressed: 0,
            yaw: 0.0,
            pitch: 0.0,
        }
    }

    /// A key or button went down or up; returns the action it triggers, if any.
    pub fn button(&mut self, binding: Binding, down: bool) -> Option<Action> {
        let action = self.bindings.action_of(binding)?;
        self.action(action, down);
        Some(action)
    }

    /// An action starts or stops, whatever is bound to it (scripted input).
    pub fn action(&mut self, action: Action, down: bool) {
        if down {
            if self.held & action.bit() == 0 {
                self.pressed |= action.bit();
            }
            self.held |= action.bit();
        } else {
            self.held &= !action.bit();
        }
    }

    /// Every key and button released (focus lost, mouse released).
    pub fn release_all(&mut self) {
        self.held = 0;
    }

    pub fn is_held(&self, action: Action) -> bool {
        self.held & action.bit() != 0
    }

    /// Raw mouse motion in pixels (right and down positive). Non-finite motion is ignored.
    pub fn mouse_motion(&mut self, dx: f64, dy: f64) {
        if !(dx.is_finite() && dy.is_finite()) {
            return;
        }
        let dy = if self.invert_y { -dy } else { dy };
        self.yaw = wrap_angle(self.yaw - dx as f32 * self.sensitivity);
        self.pitch = (self.pitch - dy as f32 * self.sensitivity).clamp(-MAX_PITCH, MAX_PITCH);
    }

    /// Turns the view to `yaw`, keeping the pitch (a teleporter's facing).
    pub fn set_yaw(&mut self, yaw: f32) {
        if yaw.is_finite() {
            self.yaw = wrap_angle(yaw);
        }
    }

    /// Sets the look angles (from the player's entity when it (re)appears).
    pub fn set_look(&mut self, yaw: f32, pitch: f32) {
        if yaw.is_finite() && pitch.is_finite() {
            self.yaw = wrap_angle(yaw);
            self.pitch = pitch.clamp(-MAX_PITCH, MAX_PITCH);
        }
    }

    /// The commands of one input frame: the look angles, the movement intent, then one-shot
    /// actions pressed since the last frame; fire repeats while held (the weapon's cooldown is
    /// the server's).
    pub fn commands(&mut self) -> Vec<ClientCommand> {
        let axis = |pos: Action, neg: Action| {
            f32::from(u8::from(self.is_held(pos))) - f32::from(u8::from(self.is_held(neg)))
        };
        let forward = axis(Action::Forward, Action::Back);
        // Screen-right is the server's negative strafe (see the module notes).
        let strafe = axis(Action::Left, Action::Right);
        let mut out = vec![
            ClientCommand::Look {
                yaw: self.yaw,
                pitch: self.pitch,
            },
            ClientCommand::Move {
                forward,
                strafe,
                run: self.is_held(Action::Run),
            },
        ];
        let fresh = |a: Action| self.pressed & a.bit() != 0;
        if fresh(Action::Jump) {
            out.push(ClientCommand::Jump);
        }
        if fresh(Action::Use) {
            out.push(ClientCommand::Use);
        }
        if fresh(Action::Respawn) {
            out.push(ClientCommand::Respawn);
        }
        if fresh(Action::Fire) || self.is_held(Action::Fire) {
            out.push(ClientCommand::Fire);
        }
        self.pressed = 0;
        out
    }
}

/// Wraps an angle into (-π, π].
pub fn wrap_angle(a: f32) -> f32 {
    use std::f32::consts::{PI, TAU};
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

/// The heading (yaw) of a rotation about +Y, as the server builds entity rotations.
pub fn yaw_of(rotation: glam::Quat) -> f32 {
    let f = rotation * glam::Vec3::Z;
    f.x.atan2(f.z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn state() -> InputState {
        InputState::new(Bindings::default(), 0.1, false)
    }

    fn movement(c: &[ClientCommand]) -> (f32, f32, bool) {
        c.iter()
            .find_map(|c| match *c {
                ClientCommand::Move {
                    forward,
                    strafe,
                    run,
                } => Some((forward, strafe, run)),
                _ => None,
            })
            .unwrap()
    }

    #[test]
    fn held_keys_move_and_screen_right_is_negative_strafe() {
        let mut s = state();
        s.button(Binding::Key(KeyCode::KeyW), true);
        s.button(Binding::Key(KeyCode::KeyD), true);
        s.button(Binding::Key(KeyCode::ShiftLeft), true);
        assert_eq!(movement(&s.commands()), (1.0, -1.0, true));
        // Still held next frame.
        assert_eq!(movement(&s.commands()), (1.0, -1.0, true));
        s.button(Binding::Key(KeyCode::KeyW), false);
        s.button(Binding::Key(KeyCode::KeyS), true);
        s.button(Binding::Key(KeyCode::KeyD), false);
        s.button(Binding::Key(KeyCode::KeyA), true);
        s.button(Binding::Key(KeyCode::ShiftLeft), false);
        assert_eq!(movement(&s.commands()), (-1.0, 1.0, false));
        s.release_all();
        assert_eq!(movement(&s.commands()), (0.0, 0.0, false));
        // Unbound keys do nothing.
        assert_eq!(s.button(Binding::Key(KeyCode::KeyQ), true), None);
    }

    #[test]
    fn holding_right_moves_the_player_towards_screen_right() {
        // The whole chain in production code: the key's command, the simulation's heading axes
        // (what the server and the predictor move along) and the camera the frame is drawn with.
        for yaw in [0.0f32, 0.7, -2.0, 3.0] {
            let mut s = state();
            s.set_look(yaw, 0.0);
            s.button(Binding::Key(KeyCode::KeyD), true);
            let (forward, strafe, _) = movement(&s.commands());
            let (ahead, right) = engine_sim::movement::heading_axes(f64::from(yaw));
            let moves = (ahead * f64::from(forward) + right * f64::from(strafe)).as_vec3();
            let camera = crate::render::camera::Camera::new(Vec3::ZERO, yaw, 0.0);
            let screen_right = camera.view().inverse().transform_vector3(Vec3::X);
            assert!(
                (moves.normalize_or_zero() - screen_right).length() < 1e-5,
                "yaw {yaw}: D moves along {moves}, the screen's right is {screen_right}"
            );
        }
    }

    #[test]
    fn taps_between_frames_are_sent_once_and_fire_repeats_while_held() {
        let mut s = state();
        s.button(Binding::Key(KeyCode::Space), true);
        s.button(Binding::Key(KeyCode::Space), false);
        s.button(Binding::Key(KeyCode::KeyE), true);
        let c = s.commands();
        assert!(c.contains(&ClientCommand::Jump) && c.contains(&ClientCommand::Use));
        let c = s.commands();
        assert!(!c.contains(&ClientCommand::Jump) && !c.contains(&ClientCommand::Use));
        s.button(Binding::Mouse(MouseButton::Left), true);
        assert!(s.commands().contains(&ClientCommand::Fire));
        assert!(s.commands().contains(&ClientCommand::Fire));
        s.button(Binding::Mouse(MouseButton::Left), false);
        assert!(!s.commands().contains(&ClientCommand::Fire));
        // Key repeat (down while held) is not a new press.
        s.button(Binding::Key(KeyCode::KeyR), true);
        s.commands();
        s.button(Binding::Key(KeyCode::KeyR), true);
        assert!(!s.commands().contains(&ClientCommand::Respawn));
    }

    #[test]
    fn the_mouse_turns_towards_the_motion_and_pitch_is_clamped() {
        let mut s = state();
        s.mouse_motion(10.0, 0.0);
        let yaw = s.yaw;
        assert!((yaw + 1.0f32.to_radians()).abs() < 1e-6, "{yaw}");
        // Turning right: the new forward leans towards the old screen-right.
        let old_right = Vec3::Z.cross(Vec3::Y);
        let new_forward = Vec3::new(yaw.sin(), 0.0, yaw.cos());
        assert!(new_forward.dot(old_right) > 0.0);
        s.mouse_motion(0.0, 100_000.0);
        assert_eq!(s.pitch, -MAX_PITCH);
        s.mouse_motion(f64::NAN, 1.0);
        assert_eq!(s.pitch, -MAX_PITCH);
        let mut inv = InputState::new(Bindings::default(), 0.1, true);
        inv.mouse_motion(0.0, 10.0);
        assert!(inv.pitch > 0.0);
        s.mouse_motion(1e9, 0.0);
        assert!(s.yaw.abs() <= std::f32::consts::PI);
        match s.commands()[0] {
            ClientCommand::Look { yaw, pitch } => assert_eq!((yaw, pitch), (s.yaw, s.pitch)),
            ref other => panic!("{other:?}"),
        }
    }

    #[test]
    fn yaw_of_inverts_the_servers_heading_rotation() {
        for yaw in [0.0f32, 1.0, -2.5, 3.1] {
            let q = glam::Quat::from_rotation_y(yaw);
            assert!((wrap_angle(yaw_of(q) - yaw)).abs() < 1e-5);
        }
    }
}
