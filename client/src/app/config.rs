//! The player's settings: `client.toml` in the user's config directory
//! (`$XDG_CONFIG_HOME/deferred-engine/` or `~/.config/deferred-engine/`), created with the
//! commented defaults on first run. Window size, vsync and fullscreen, mouse sensitivity, the
//! player name and the key bindings. An invalid file is reported with its line and the reason,
//! and the client runs with the defaults instead (a broken settings file must not stop anyone
//! from playing); the file is never overwritten once it exists.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;
use winit::event::MouseButton;
use winit::keyboard::KeyCode;

use super::input::{Action, Binding, Bindings};

/// Every client setting.
#[derive(Debug, Clone, PartialEq)]
pub struct ClientConfig {
    pub width: u32,
    pub height: u32,
    pub vsync: bool,
    pub fullscreen: bool,
    /// Degrees of turn per pixel of mouse motion.
    pub sensitivity: f32,
    pub invert_y: bool,
    pub name: String,
    /// Predict the own player's movement (client-side prediction with reconciliation).
    pub predict: bool,
    /// The graphics preset.
    pub quality: crate::render::Quality,
    /// The wgpu backend (`--backend` and `WGPU_BACKEND` override it).
    pub backend: crate::render::Backend,
    pub bindings: Bindings,
}

impl Default for ClientConfig {
    fn default() -> Self {
        Self {
            width: 1280,
            height: 720,
            vsync: true,
            fullscreen: false,
            sensitivity: 0.12,
            invert_y: false,
            name: "player".into(),
            predict: true,
            quality: crate::render::Quality::High,
            backend: crate::render::Backend::Auto,
            bindings: Bindings::default(),
        }
    }
}

/// The defaults as written on first run, one comment per key.
pub const DEFAULT_CONFIG_TOML: &str = r#"# Deferred-engine client settings. Delete this file to get the defaults back.

[window]
# Window size in pixels when not fullscreen (200..=8192).
width = 1280
height = 720
# Wait for the display's refresh (no tearing); false presents as fast as possible.
vsync = true
# Start fullscreen (F11 toggles while playing).
fullscreen = false

[graphics]
# "high" runs every pass; "medium" drops depth of field and motion blur; "low" also drops SSAO
# and renders at half width and height, scaled up to the window (for slow or software GPUs).
quality = "high"
# The GPU API: "auto" (the best adapter of any), "vulkan", "gl" (OpenGL 3.3 / GLES 3), "metal"
# or "dx12". `--backend` and the WGPU_BACKEND environment variable override it.
backend = "auto"

[mouse]
# Degrees of turn per pixel of mouse motion (0 < sensitivity <= 10).
sensitivity = 0.12
invert_y = false

[player]
# The name other players see (1..=32 characters).
name = "player"

[net]
# Move your own player at once, predicted with the server's own movement code, and correct it
# smoothly when the server disagrees; false waits for the server (a round trip plus the
# interpolation delay). `--no-predict` turns it off for one run.
predict = true

# Key bindings: a key (a letter, a digit, Space, ShiftLeft, ShiftRight, ControlLeft, AltLeft,
# Tab, Enter, Backspace, Up, Down, Left, Right, F1..F10) or a mouse button (MouseLeft,
# MouseRight, MouseMiddle); several alternatives separated by commas, e.g. "W, Up".
# Esc (release the mouse), F3 (debug overlay), F11 (fullscreen) and F12 (screenshot) are fixed.
[keys]
forward = "W, Up"
back = "S, Down"
left = "A, Left"
right = "D, Right"
jump = "Space"
run = "ShiftLeft"
fire = "MouseLeft"
use = "E"
respawn = "R"
"#;

/// An invalid settings file: where and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read: {reason}")]
    Read { path: String, reason: String },
    #[error("{path} line {line}: {reason}")]
    Invalid {
        path: String,
        line: usize,
        reason: String,
    },
}

#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct FileConfig {
    window: FileWindow,
    graphics: FileGraphics,
    mouse: FileMouse,
    player: FilePlayer,
    net: FileNet,
    keys: BTreeMap<String, toml::Spanned<String>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct FileNet {
    predict: Option<bool>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct FileWindow {
    width: Option<toml::Spanned<u32>>,
    height: Option<toml::Spanned<u32>>,
    vsync: Option<bool>,
    fullscreen: Option<bool>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct FileGraphics {
    quality: Option<toml::Spanned<String>>,
    backend: Option<toml::Spanned<String>>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct FileMouse {
    sensitivity: Option<toml::Spanned<f32>>,
    invert_y: Option<bool>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct FilePlayer {
    name: Option<toml::Spanned<String>>,
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

impl ClientConfig {
    /// Parses a settings document; `path` names it in errors. Keys left out keep their
    /// defaults; a binding given replaces that action's default bindings.
    pub fn from_toml(text: &str, path: &str) -> Result<Self, ConfigError> {
        let invalid = |offset: usize, reason: String| ConfigError::Invalid {
            path: path.to_string(),
            line: line_of(text, offset),
            reason,
        };
        let file: FileConfig = toml::from_str(text).map_err(|e| {
            invalid(
                e.span().map_or(0, |s| s.start),
                e.message().trim().to_string(),
            )
        })?;
        let mut c = Self::default();
        for (slot, value, name) in [
            (&mut c.width, &file.window.width, "window.width"),
            (&mut c.height, &file.window.height, "window.height"),
        ] {
            if let Some(v) = value {
                if !(200..=8192).contains(v.get_ref()) {
                    return Err(invalid(
                        v.span().start,
                        format!("{name} = {} is outside 200..=8192", v.get_ref()),
                    ));
                }
                *slot = *v.get_ref();
            }
        }
        c.vsync = file.window.vsync.unwrap_or(c.vsync);
        c.fullscreen = file.window.fullscreen.unwrap_or(c.fullscreen);
        c.invert_y = file.mouse.invert_y.unwrap_or(c.invert_y);
        c.predict = file.net.predict.unwrap_or(c.predict);
        if let Some(s) = &file.mouse.sensitivity {
            let v = *s.get_ref();
            if !(v.is_finite() && v > 0.0 && v <= 10.0) {
                return Err(invalid(
                    s.span().start,
                    format!("mouse.sensitivity = {v} must be in (0, 10] degrees per pixel"),
                ));
            }
            c.sensitivity = v;
        }
        if let Some(q) = &file.graphics.quality {
            c.quality = crate::render::Quality::parse(q.get_ref().trim()).ok_or_else(|| {
                invalid(
                    q.span().start,
                    format!(
                        "graphics.quality = \"{}\" is not one of low, medium, high",
                        q.get_ref()
                    ),
                )
            })?;
        }
        if let Some(b) = &file.graphics.backend {
            c.backend = crate::render::Backend::parse(b.get_ref()).ok_or_else(|| {
                invalid(
                    b.span().start,
                    format!(
                        "graphics.backend = \"{}\" is not one of auto, vulkan, gl, metal, dx12",
                        b.get_ref()
                    ),
                )
            })?;
        }
        if let Some(n) = &file.player.name {
            let name = n.get_ref().trim();
            if name.is_empty() || name.chars().count() > 32 || name.chars().any(char::is_control) {
                return Err(invalid(
                    n.span().start,
                    "player.name must be 1..=32 printable characters".into(),
                ));
            }
            c.name = name.to_string();
        }
        for (action_name, value) in &file.keys {
            let Some(action) = Action::ALL.into_iter().find(|a| a.name() == action_name) else {
                return Err(invalid(
                    value.span().start,
                    format!(
                        "unknown action `{action_name}` (actions: {})",
                        Action::ALL.map(Action::name).join(", ")
                    ),
                ));
            };
            let mut bound = Vec::new();
            for part in value.get_ref().split(',') {
                let part = part.trim();
                let binding = parse_binding(part)
                    .ok_or_else(|| invalid(value.span().start, unknown_key(action_name, part)))?;
                bound.push(binding);
            }
            c.bindings.set(action, bound);
        }
        if let Some((binding, a, b)) = c.bindings.conflict() {
            let offset = file
                .keys
                .get(b.name())
                .or_else(|| file.keys.get(a.name()))
                .map_or(0, |v| v.span().start);
            return Err(invalid(
                offset,
                format!(
                    "{} is bound to both `{}` and `{}`",
                    binding_name(binding),
                    a.name(),
                    b.name()
                ),
            ));
        }
        Ok(c)
    }

    /// Reads a settings file.
    pub fn from_file(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_toml(&text, &path.display().to_string())
    }
}

fn unknown_key(action: &str, key: &str) -> String {
    format!(
        "`{key}` (for `{action}`) is not a key or mouse button this client knows; use a letter, \
         a digit, Space, ShiftLeft, ControlLeft, AltLeft, Tab, Enter, Up, Down, Left, Right, \
         F1..F10, MouseLeft, MouseRight or MouseMiddle"
    )
}

/// The default settings file: `$XDG_CONFIG_HOME/deferred-engine/client.toml`, else
/// `$HOME/.config/deferred-engine/client.toml`; `None` without either variable.
pub fn default_config_path() -> Option<PathBuf> {
    let base = std::env::var_os("XDG_CONFIG_HOME")
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME")
                .filter(|v| !v.is_empty())
                .map(|h| PathBuf::from(h).join(".config"))
        })?;
    Some(base.join("deferred-engine").join("client.toml"))
}

/// What loading the settings gave: the settings to use, and what the player should be told.
#[derive(Debug, Clone, PartialEq)]
pub struct Loaded {
    pub config: ClientConfig,
    pub path: Option<PathBuf>,
    /// The file was invalid or unreadable and the defaults are in use.
    pub error: Option<ConfigError>,
    /// The file did not exist and the defaults were written there.
    pub created: bool,
}

/// Loads `path` (or the default path): a missing file is created with the defaults; an
/// invalid one is reported and the defaults used.
pub fn load(path: Option<&Path>) -> Loaded {
    let Some(path) = path.map(Path::to_path_buf).or_else(default_config_path) else {
        return Loaded {
            config: ClientConfig::default(),
            path: None,
            error: None,
            created: false,
        };
    };
    if !path.exists() {
        let written = path
            .parent()
            .map_or(Ok(()), std::fs::create_dir_all)
            .and_then(|()| std::fs::write(&path, DEFAULT_CONFIG_TOML));
        return Loaded {
            config: ClientConfig::default(),
            error: written.as_ref().err().map(|e| ConfigError::Read {
                path: path.display().to_string(),
                reason: format!("cannot create it with the defaults: {e}"),
            }),
            created: written.is_ok(),
            path: Some(path),
        };
    }
    match ClientConfig::from_file(&path) {
        Ok(config) => Loaded {
            config,
            path: Some(path),
            error: None,
            created: false,
        },
        Err(e) => Loaded {
            config: ClientConfig::default(),
            path: Some(path),
            error: Some(e),
            created: false,
        },
    }
}

const NAMED_KEYS: [(&str, KeyCode); 22] = [
    ("Space", KeyCode::Space),
    ("ShiftLeft", KeyCode::ShiftLeft),
    ("ShiftRight", KeyCode::ShiftRight),
    ("ControlLeft", KeyCode::ControlLeft),
    ("ControlRight", KeyCode::ControlRight),
    ("AltLeft", KeyCode::AltLeft),
    ("Tab", KeyCode::Tab),
    ("Enter", KeyCode::Enter),
    ("Backspace", KeyCode::Backspace),
    ("Up", KeyCode::ArrowUp),
    ("Down", KeyCode::ArrowDown),
    ("Left", KeyCode::ArrowLeft),
    ("Right", KeyCode::ArrowRight),
    ("F1", KeyCode::F1),
    ("F2", KeyCode::F2),
    ("F4", KeyCode::F4),
    ("F5", KeyCode::F5),
    ("F6", KeyCode::F6),
    ("F7", KeyCode::F7),
    ("F8", KeyCode::F8),
    ("F9", KeyCode::F9),
    ("F10", KeyCode::F10),
];

const LETTERS: [KeyCode; 26] = [
    KeyCode::KeyA,
    KeyCode::KeyB,
    KeyCode::KeyC,
    KeyCode::KeyD,
    KeyCode::KeyE,
    KeyCode::KeyF,
    KeyCode::KeyG,
    KeyCode::KeyH,
    KeyCode::KeyI,
    KeyCode::KeyJ,
    KeyCode::KeyK,
    KeyCode::KeyL,
    KeyCode::KeyM,
    KeyCode::KeyN,
    KeyCode::KeyO,
    KeyCode::KeyP,
    KeyCode::KeyQ,
    KeyCode::KeyR,
    KeyCode::KeyS,
    KeyCode::KeyT,
    KeyCode::KeyU,
    KeyCode::KeyV,
    KeyCode::KeyW,
    KeyCode::KeyX,
    KeyCode::KeyY,
    KeyCode::KeyZ,
];

const DIGITS: [KeyCode; 10] = [
    KeyCode::Digit0,
    KeyCode::Digit1,
    KeyCode::Digit2,
    KeyCode::Digit3,
    KeyCode::Digit4,
    KeyCode::Digit5,
    KeyCode::Digit6,
    KeyCode::Digit7,
    KeyCode::Digit8,
    KeyCode::Digit9,
];

/// Parses a binding name as written in `client.toml` (case-insensitive).
pub fn parse_binding(name: &str) -> Option<Binding> {
    let lower = name.to_ascii_lowercase();
    match lower.as_str() {
        "mouseleft" => return Some(Binding::Mouse(MouseButton::Left)),
        "mouseright" => return Some(Binding::Mouse(MouseButton::Right)),
        "mousemiddle" => return Some(Binding::Mouse(MouseButton::Middle)),
        _ => {}
    }
    if let [c] = lower.as_bytes() {
        if c.is_ascii_lowercase() {
            return Some(Binding::Key(LETTERS[usize::from(c - b'a')]));
        }
        if c.is_ascii_digit() {
            return Some(Binding::Key(DIGITS[usize::from(c - b'0')]));
        }
    }
    NAMED_KEYS
        .iter()
        .find(|(n, _)| n.eq_ignore_ascii_case(name))
        .map(|&(_, k)| Binding::Key(k))
}

/// The name of a binding as `client.toml` writes it.
pub fn binding_name(binding: Binding) -> String {
    match binding {
        Binding::Mouse(MouseButton::Left) => "MouseLeft".into(),
        Binding::Mouse(MouseButton::Right) => "MouseRight".into(),
        Binding::Mouse(MouseButton::Middle) => "MouseMiddle".into(),
        Binding::Mouse(other) => format!("{other:?}"),
        Binding::Key(k) => {
            if let Some(i) = LETTERS.iter().position(|&l| l == k) {
                return char::from(b'A' + i as u8).to_string();
            }
            if let Some(i) = DIGITS.iter().position(|&d| d == k) {
                return char::from(b'0' + i as u8).to_string();
            }
            NAMED_KEYS
                .iter()
                .find(|(_, key)| *key == k)
                .map_or_else(|| format!("{k:?}"), |(n, _)| (*n).to_string())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_written_defaults_parse_to_the_defaults() {
        let parsed = ClientConfig::from_toml(DEFAULT_CONFIG_TOML, "client.toml").unwrap();
        assert_eq!(parsed, ClientConfig::default());
    }

    #[test]
    fn settings_and_bindings_override_the_defaults() {
        let c = ClientConfig::from_toml(
            "[mouse]\nsensitivity = 0.5\n[graphics]\nquality = \"low\"\nbackend = \"GL\"\n[keys]\nforward = \"I\"\nfire = \"MouseRight, F\"\n",
            "t",
        )
        .unwrap();
        assert_eq!(c.sensitivity, 0.5);
        assert_eq!(c.quality, crate::render::Quality::Low);
        assert_eq!(c.backend, crate::render::Backend::Gl);
        assert_eq!(
            c.bindings.action_of(Binding::Key(KeyCode::KeyI)),
            Some(Action::Forward)
        );
        assert_eq!(c.bindings.action_of(Binding::Key(KeyCode::KeyW)), None);
        assert_eq!(
            c.bindings.action_of(Binding::Mouse(MouseButton::Right)),
            Some(Action::Fire)
        );
        assert_eq!(
            c.bindings.action_of(Binding::Key(KeyCode::KeyF)),
            Some(Action::Fire)
        );
    }

    #[test]
    fn invalid_files_name_the_line_and_the_reason() {
        let cases = [
            ("[window]\nwidth = 100\n", 2, "outside"),
            ("[mouse]\n\nsensitivity = -1\n", 3, "sensitivity"),
            ("[keys]\njump = \"Banana\"\n", 2, "Banana"),
            ("[keys]\nfly = \"F\"\n", 2, "unknown action"),
            ("[window]\nvsync = \"yes\"\n", 2, "bool"),
            ("[colour]\nx = 1\n", 1, "unknown field"),
            ("[keys]\nfire = \"Space\"\n", 2, "both"),
            ("[window\n", 1, ""),
            (
                "[graphics]\n\nquality = \"ultra\"\n",
                3,
                "low, medium, high",
            ),
            (
                "[graphics]\nbackend = \"directx9\"\n",
                2,
                "auto, vulkan, gl, metal, dx12",
            ),
        ];
        for (text, line, needle) in cases {
            match ClientConfig::from_toml(text, "client.toml") {
                Err(ConfigError::Invalid {
                    line: l, reason, ..
                }) => {
                    assert_eq!(l, line, "{text:?}: {reason}");
                    assert!(reason.contains(needle), "{text:?}: {reason}");
                }
                other => panic!("{text:?} gave {other:?}"),
            }
        }
    }

    #[test]
    fn first_run_writes_the_defaults_and_a_broken_file_falls_back() {
        let dir = std::env::temp_dir().join(format!("client-config-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let path = dir.join("nested").join("client.toml");
        let first = load(Some(&path));
        assert!(first.created && first.error.is_none());
        assert_eq!(std::fs::read_to_string(&path).unwrap(), DEFAULT_CONFIG_TOML);
        std::fs::write(&path, "[mouse]\nsensitivity = 0.3\n").unwrap();
        assert_eq!(load(Some(&path)).config.sensitivity, 0.3);
        std::fs::write(&path, "[mouse]\nsensitivity = \"fast\"\n").unwrap();
        let broken = load(Some(&path));
        assert_eq!(broken.config, ClientConfig::default());
        let message = broken.error.unwrap().to_string();
        assert!(message.contains("line 2"), "{message}");
        // The player's file is left as it was.
        assert!(std::fs::read_to_string(&path).unwrap().contains("fast"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn binding_names_round_trip() {
        for name in ["W", "7", "Space", "ShiftLeft", "Up", "F10", "MouseLeft"] {
            let b = parse_binding(name).unwrap();
            assert_eq!(binding_name(b), name);
        }
        assert_eq!(parse_binding("w"), parse_binding("W"));
        assert!(parse_binding("").is_none() && parse_binding("F3").is_none());
    }
}
