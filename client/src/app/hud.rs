//! What the player reads on screen, as [`HudLayer`] shapes and text: one screen per connection
//! state (connecting with its progress, loading the map, disconnected with the server's reason,
//! reconnecting with a countdown), and in game the crosshair, health, ammunition, match state
//! and the message feed (kills, the match's end, operator notices), plus the F3 debug overlay
//! (frame rate and time, GPU time per pass, ping, loss, snapshot rate, interpolation delay,
//! entity count). Pure layout from plain data; tested without a GPU.

use std::time::Duration;

use crate::render::HudLayer;
use crate::render::font;

const WHITE: [f32; 4] = [1.0, 1.0, 1.0, 1.0];
const DIM: [f32; 4] = [0.75, 0.78, 0.82, 1.0];
const PANEL: [f32; 4] = [0.0, 0.0, 0.0, 0.55];
const ACCENT: [f32; 4] = [0.35, 0.75, 1.0, 1.0];
const WARN: [f32; 4] = [1.0, 0.45, 0.3, 1.0];
const GOOD: [f32; 4] = [0.45, 0.95, 0.5, 1.0];

/// The screen to show.
#[derive(Debug, Clone, PartialEq)]
pub enum Screen {
    /// Handshaking with the server; `stage` of [`CONNECT_STAGES`] reached.
    Connecting {
        server: String,
        attempt: u32,
        stage: usize,
        elapsed: Duration,
    },
    /// Joined; the map is loading or the first snapshot has not arrived.
    Loading {
        map: String,
        stage: usize,
    },
    InGame,
    /// The connection dropped and the client will try again in `remaining`.
    Reconnecting {
        attempt: u32,
        remaining: Duration,
        last: String,
    },
    /// The session is over.
    Disconnected {
        reason: String,
    },
}

/// The steps of joining, in order.
pub const CONNECT_STAGES: [&str; 4] = [
    "QUIC handshake",
    "joining the game",
    "loading the map",
    "waiting for the first snapshot",
];

/// The in-game state the HUD shows.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HudState {
    pub health: Option<(f32, f32)>,
    /// Armour points, shown beside the health while there are any.
    pub armour: Option<f32>,
    pub ammo: Option<(u32, u32)>,
    pub alive: bool,
    /// "first to N frags — you 3, leader 5", or the winner.
    pub match_line: Option<String>,
    /// Recent messages with the time (seconds) they arrived.
    pub messages: Vec<(f64, String)>,
    /// A one-line warning shown until dismissed (e.g. an invalid settings file).
    pub warning: Option<String>,
    /// Whether the mouse is captured (else a hint to click).
    pub mouse_captured: bool,
    /// A spectator's line (who it follows and its keys), in the bottom band.
    pub spectating: Option<String>,
}

/// How long a message stays on screen.
pub const MESSAGE_SECONDS: f64 = 6.0;
/// Most messages kept.
const MAX_MESSAGES: usize = 6;

impl HudState {
    /// Adds a message at `now` (seconds), dropping the oldest beyond the limit.
    pub fn push_message(&mut self, now: f64, text: String) {
        self.messages.push((now, text));
        if self.messages.len() > MAX_MESSAGES {
            self.messages.remove(0);
        }
    }

    /// Forgets messages older than [`MESSAGE_SECONDS`].
    pub fn expire(&mut self, now: f64) {
        self.messages.retain(|(t, _)| now - t < MESSAGE_SECONDS);
    }
}

/// The numbers of the debug overlay.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DebugStats {
    pub fps: f64,
    pub frame_ms: f64,
    pub gpu_passes: Vec<(&'static str, f64)>,
    pub ping_ms: Option<f64>,
    pub loss_percent: f64,
    pub snapshots_per_s: f64,
    pub interp_ms: f64,
    pub entities: usize,
    pub stale: usize,
    pub particles: usize,
    pub adapter: String,
    pub server_tick: Option<f64>,
    /// Client-side prediction, when on.
    pub prediction: Option<PredictionLine>,
}

/// The prediction's figures for the overlay.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PredictionLine {
    /// Predicted vs authoritative position at the last checked tick, millimetres.
    pub error_mm: f64,
    pub corrections_per_s: f64,
    /// Ticks replayed this frame.
    pub replayed: u32,
    /// The correction still being smoothed away, millimetres.
    pub offset_mm: f64,
}

fn centred(layer: &mut HudLayer, w: f32, y: f32, scale: f32, color: [f32; 4], text: &str) {
    let tw = HudLayer::text_width(text, scale);
    layer.text(((w - tw) * 0.5).max(4.0), y, scale, color, text);
}

fn scale_for(width: f32) -> f32 {
    (width / 640.0).clamp(1.0, 4.0).floor()
}

/// The HUD's pixel scale: 640x360 at 1, growing with the smaller of the two ratios, so a
/// wide window does not scale the HUD past its height.
fn scale_for_size(width: f32, height: f32) -> f32 {
    (width / 640.0).min(height / 360.0).clamp(1.0, 4.0).floor()
}

/// Lays out a connection-state screen over a dark background.
pub fn screen(layer: &mut HudLayer, size: (u32, u32), s: &Screen) {
    let (w, h) = (size.0 as f32, size.1 as f32);
    let k = scale_for(w);
    let big = 2.0 * k;
    let mut y = h * 0.38;
    match s {
        Screen::Connecting {
            server,
            attempt,
            stage,
            elapsed,
        } => {
            centred(layer, w, y, big, WHITE, &format!("Connecting to {server}"));
            y += 30.0 * k;
            progress(layer, w, y, k, *stage);
            y += 24.0 * k;
            let attempt = if *attempt > 1 {
                format!("attempt {attempt}, ")
            } else {
                String::new()
            };
            let detail = format!(
                "{} ({attempt}{:.1} s)",
                CONNECT_STAGES[(*stage).min(3)],
                elapsed.as_secs_f64()
            );
            centred(layer, w, y, k, DIM, &detail);
        }
        Screen::Loading { map, stage } => {
            centred(layer, w, y, big, WHITE, &format!("Loading {map}"));
            y += 30.0 * k;
            progress(layer, w, y, k, *stage);
            y += 24.0 * k;
            centred(layer, w, y, k, DIM, CONNECT_STAGES[(*stage).min(3)]);
        }
        Screen::Reconnecting {
            attempt,
            remaining,
            last,
        } => {
            centred(layer, w, y, big, WARN, "Connection lost");
            y += 30.0 * k;
            centred(layer, w, y, k, DIM, last);
            y += 18.0 * k;
            centred(
                layer,
                w,
                y,
                k,
                WHITE,
                &format!(
                    "Reconnecting in {:.1} s (attempt {attempt})",
                    remaining.as_secs_f64()
                ),
            );
        }
        Screen::Disconnected { reason } => {
            centred(layer, w, y, big, WARN, "Disconnected");
            y += 30.0 * k;
            for line in wrap(reason, ((w / (6.0 * k)) as usize).clamp(20, 120)) {
                centred(layer, w, y, k, WHITE, &line);
                y += 14.0 * k;
            }
            y += 10.0 * k;
            centred(layer, w, y, k, DIM, "Close the window to quit");
        }
        Screen::InGame => {}
    }
}

fn progress(layer: &mut HudLayer, w: f32, y: f32, k: f32, stage: usize) {
    let bw = (w * 0.4).max(120.0);
    let x = (w - bw) * 0.5;
    let done = (stage.min(CONNECT_STAGES.len()) as f32) / CONNECT_STAGES.len() as f32;
    layer.rect(x, y, bw, 8.0 * k, PANEL);
    layer.rect(x, y, bw * done.max(0.02), 8.0 * k, ACCENT);
    layer.rect_outline(x, y, bw, 8.0 * k, 1.0, DIM);
}

/// Splits `text` into lines of at most `width` characters at spaces.
pub fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split_whitespace() {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > width {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

/// Lays out the in-game HUD and, when `debug` is given, the debug overlay.
pub fn in_game(layer: &mut HudLayer, size: (u32, u32), hud: &HudState, debug: Option<&DebugStats>) {
    let (w, h) = (size.0 as f32, size.1 as f32);
    let k = scale_for_size(w, h);
    // The layout, which holds at every size from 640x360 up (k grows with the smaller of the
    // two): the bottom band (health, armour, ammo or the spectator's line), the debug overlay
    // on the left above it, and everything else in the span right of the overlay: the match
    // line top centre, messages top right, the death notice below them, the warning above the
    // band. Texts too long for their box are cut with "...".
    let band_top = h - 34.0 * k;
    let left = match debug {
        Some(d) => {
            layer.begin("overlay");
            overlay(
                layer,
                k,
                d,
                (w * 0.5 - 14.0 * k).max(60.0 * k),
                band_top - 6.0 * k,
            ) + 8.0 * k
        }
        None => 0.0,
    };
    let span = (left, w);
    let span_w = w - left;
    // Crosshair.
    layer.begin("crosshair");
    let (cx, cy) = ((w * 0.5).floor(), (h * 0.5).floor());
    let (gap, len, t) = (3.0 * k, 7.0 * k, k.max(1.0));
    for (dx, dy) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
        layer.line(
            [cx + dx * gap, cy + dy * gap],
            [cx + dx * (gap + len), cy + dy * (gap + len)],
            t,
            WHITE,
        );
    }
    // Health and ammunition, bottom left and bottom right.
    let bottom = h - 28.0 * k;
    if let Some((health, max)) = hud.health {
        layer.begin("health");
        let frac = if max > 0.0 {
            (health / max).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let colour = if frac > 0.3 { GOOD } else { WARN };
        layer.rect(10.0 * k, bottom - 4.0 * k, 150.0 * k, 24.0 * k, PANEL);
        layer.rect(
            14.0 * k,
            bottom + 10.0 * k,
            (142.0 * k * frac).max(0.0),
            5.0 * k,
            colour,
        );
        layer.text(
            14.0 * k,
            bottom - 1.0 * k,
            k,
            colour,
            &format!("HEALTH {:.0}", health.max(0.0)),
        );
    }
    if let Some(armour) = hud.armour.filter(|a| *a >= 0.5) {
        layer.begin("armour");
        layer.rect(166.0 * k, bottom - 4.0 * k, 110.0 * k, 24.0 * k, PANEL);
        layer.text(
            170.0 * k,
            bottom - 1.0 * k,
            k,
            WHITE,
            &format!("ARMOUR {armour:.0}"),
        );
    }
    if let Some((ammo, max)) = hud.ammo {
        layer.begin("ammo");
        let text = format!("AMMO {ammo}/{max}");
        let tw = HudLayer::text_width(&text, 1.5 * k);
        layer.rect(
            w - tw - 20.0 * k,
            bottom - 4.0 * k,
            tw + 10.0 * k,
            24.0 * k,
            PANEL,
        );
        let colour = if ammo == 0 { WARN } else { WHITE };
        layer.text(w - tw - 15.0 * k, bottom + 1.0 * k, 1.5 * k, colour, &text);
    }
    if let Some(line) = &hud.spectating {
        layer.begin("spectating");
        let line = fit(line, w - 300.0 * k, k);
        centred(layer, w, bottom + 2.0 * k, k, ACCENT, &line);
    }
    // Match state, top centre of the span.
    if let Some(line) = &hud.match_line {
        layer.begin("match");
        let line = fit(line, span_w - 24.0 * k, k);
        let tw = HudLayer::text_width(&line, k);
        let x = left + (span_w - tw) * 0.5;
        layer.rect(x - 6.0 * k, 6.0 * k, tw + 12.0 * k, 16.0 * k, PANEL);
        layer.text(x, 10.0 * k, k, WHITE, &line);
    }
    // Messages, top right, newest last, at most 45 % of the span wide.
    let mut y = 30.0 * k;
    for (_, text) in &hud.messages {
        layer.begin("message");
        let text = fit(text, span_w * 0.45, k);
        let tw = HudLayer::text_width(&text, k);
        layer.rect(
            w - tw - 16.0 * k,
            y - 3.0 * k,
            tw + 10.0 * k,
            14.0 * k,
            PANEL,
        );
        layer.text(w - tw - 11.0 * k, y, k, WHITE, &text);
        y += 16.0 * k;
    }
    // Below the messages' six rows.
    if !hud.alive && hud.health.is_some() {
        layer.begin("dead");
        let y = 30.0 * k + 16.0 * k * MAX_MESSAGES as f32 + 8.0 * k;
        centred_in(layer, span, y, 2.0 * k, WARN, "You are dead");
        centred_in(layer, span, y + 24.0 * k, k, WHITE, "Press respawn (R)");
    }
    if let Some(warning) = &hud.warning {
        layer.begin("warning");
        let cols = ((span_w - 16.0 * k) / (6.0 * k)).max(8.0) as usize;
        let lines = wrap(warning, cols.min(160));
        let lines = &lines[..lines.len().min(3)];
        let mut y = band_top - 8.0 * k - 14.0 * k * lines.len() as f32;
        for l in lines {
            centred_in(layer, span, y, k, WARN, l);
            y += 14.0 * k;
        }
    }
    if !hud.mouse_captured {
        layer.begin("capture hint");
        let hint = fit(
            "Click to capture the mouse (Esc releases it)",
            span_w - 16.0 * k,
            k,
        );
        centred_in(layer, span, h * 0.62, k, DIM, &hint);
    }
}

/// `text` cut with "..." to fit `max_px` at `scale`.
fn fit(text: &str, max_px: f32, scale: f32) -> String {
    let cell = font::CELL_W as f32 * scale;
    let room = (max_px / cell).floor().max(0.0) as usize;
    let n = text.chars().count();
    if n <= room {
        return text.to_string();
    }
    let keep = room.saturating_sub(3);
    let mut out: String = text.chars().take(keep).collect();
    out.push_str(&"..."[..room.min(3)]);
    out
}

/// `text` centred between `x0` and `x1`.
fn centred_in(
    layer: &mut HudLayer,
    (x0, x1): (f32, f32),
    y: f32,
    scale: f32,
    color: [f32; 4],
    text: &str,
) {
    let tw = HudLayer::text_width(text, scale);
    layer.text(
        (x0 + (x1 - x0 - tw) * 0.5).max(x0 + 4.0),
        y,
        scale,
        color,
        text,
    );
}

/// The debug overlay's lines.
pub fn overlay_lines(d: &DebugStats) -> Vec<String> {
    let mut lines = vec![
        format!("{:.0} fps  {:.1} ms/frame", d.fps, d.frame_ms),
        format!(
            "ping {}  loss {:.1}%",
            d.ping_ms.map_or("-".into(), |p| format!("{p:.1} ms")),
            d.loss_percent
        ),
        format!(
            "snapshots {:.0}/s  interp {:.0} ms",
            d.snapshots_per_s, d.interp_ms
        ),
        format!(
            "entities {} ({} stale)  particles {}",
            d.entities, d.stale, d.particles
        ),
        format!(
            "server tick {}",
            d.server_tick.map_or("-".into(), |t| format!("{t:.0}"))
        ),
    ];
    lines.push(match d.prediction {
        Some(p) => format!(
            "predict err {:.1} mm  fix {:.1}/s  replay {}  smooth {:.0} mm",
            p.error_mm, p.corrections_per_s, p.replayed, p.offset_mm
        ),
        None => "predict off".into(),
    });
    if d.gpu_passes.is_empty() {
        lines.push("gpu n/a (no timestamp queries on this adapter)".into());
    } else {
        let total: f64 = d.gpu_passes.iter().map(|(_, ms)| ms).sum();
        lines.push(format!("gpu {total:.2} ms"));
        for (name, ms) in &d.gpu_passes {
            lines.push(format!("  {name:<14} {ms:6.2} ms"));
        }
    }
    if !d.adapter.is_empty() {
        lines.push(d.adapter.clone());
    }
    lines
}

/// Draws the overlay from the top left to at most `max_right` and `max_y` (longer lines cut,
/// lines past the bottom summed up in a last one); its right edge.
fn overlay(layer: &mut HudLayer, k: f32, d: &DebugStats, max_right: f32, max_y: f32) -> f32 {
    let mut lines = overlay_lines(d);
    let rows = (((max_y - 18.0 * k) / (12.0 * k)).floor().max(1.0)) as usize;
    if lines.len() > rows {
        let hidden = lines.len() + 1 - rows;
        lines.truncate(rows - 1);
        lines.push(format!("(+{hidden} lines: a larger window shows them)"));
    }
    let lines: Vec<String> = lines
        .iter()
        .map(|l| fit(l, max_right - 18.0 * k, k))
        .collect();
    let width = lines
        .iter()
        .map(|l| HudLayer::text_width(l, k))
        .fold(0.0, f32::max);
    layer.rect(
        6.0 * k,
        6.0 * k,
        width + 12.0 * k,
        (lines.len() as f32 * 12.0 + 8.0) * k,
        PANEL,
    );
    let mut y = 10.0 * k;
    for l in &lines {
        layer.text(12.0 * k, y, k, ACCENT, l);
        y += 12.0 * k;
    }
    6.0 * k + width + 12.0 * k
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fullest HUD: every panel, six long messages, a long warning, dead, the mouse free,
    /// and an overlay with twenty GPU passes.
    fn crowded() -> (HudState, DebugStats) {
        let hud = HudState {
            health: Some((12.0, 100.0)),
            armour: Some(75.0),
            ammo: Some((0, 200)),
            alive: false,
            match_line: Some(
                "first to 30 frags - you 12, leader 29 (a_very_long_player_name_indeed)".into(),
            ),
            messages: (0..6)
                .map(|i| {
                    (
                        0.0,
                        format!("message {i}: somebody_with_a_long_name killed another_long_name"),
                    )
                })
                .collect(),
            warning: Some(
                "client.toml line 12: unknown key `fulscreen`; using the default settings for \
                 everything in that file until it is fixed"
                    .into(),
            ),
            mouse_captured: false,
            spectating: None,
        };
        let debug = DebugStats {
            fps: 59.9,
            frame_ms: 16.7,
            ping_ms: Some(123.4),
            loss_percent: 2.5,
            snapshots_per_s: 30.0,
            interp_ms: 80.0,
            entities: 1234,
            stale: 12,
            particles: 5000,
            adapter: "llvmpipe (LLVM 15.0.6, 256 bits) Vulkan 1.3 on a long driver name".into(),
            server_tick: Some(123456.0),
            prediction: Some(PredictionLine {
                error_mm: 12.5,
                corrections_per_s: 3.0,
                replayed: 12,
                offset_mm: 40.0,
            }),
            gpu_passes: (0..20)
                .map(|i| (PASS_NAMES[i % PASS_NAMES.len()], 1.25))
                .collect(),
        };
        (hud, debug)
    }

    const PASS_NAMES: [&str; 5] = ["gbuffer", "shadows", "light", "ssao", "bloom"];

    fn overlapping(layer: &HudLayer, size: (u32, u32)) -> Vec<String> {
        let (w, h) = (size.0 as f32, size.1 as f32);
        let b = layer.element_bounds();
        let mut bad = Vec::new();
        for (i, (na, a)) in b.iter().enumerate() {
            if a[0] < -0.5 || a[1] < -0.5 || a[2] > w + 0.5 || a[3] > h + 0.5 {
                bad.push(format!("{na} {a:?} leaves the {w}x{h} screen"));
            }
            for (nb, c) in &b[i + 1..] {
                let apart = a[2] <= c[0] || c[2] <= a[0] || a[3] <= c[1] || c[3] <= a[1];
                if !apart {
                    bad.push(format!("{na} {a:?} overlaps {nb} {c:?}"));
                }
            }
        }
        bad
    }

    #[test]
    fn the_in_game_hud_never_overlaps_itself_at_any_size() {
        let (hud, debug) = crowded();
        let mut sizes = vec![
            (640, 360),
            (800, 600),
            (1024, 768),
            (1280, 720),
            (1366, 768),
        ];
        sizes.extend([
            (1920, 1080),
            (2560, 1080),
            (2560, 1440),
            (3440, 1440),
            (3840, 2160),
        ]);
        sizes.extend([
            (640, 1000),
            (5120, 1440),
            (700, 400),
            (1279, 719),
            (1281, 721),
        ]);
        for w in (640..=2000).step_by(97) {
            for h in (360..=1200).step_by(89) {
                sizes.push((w, h));
            }
        }
        let mut layer = HudLayer::new();
        for size in sizes {
            for with_debug in [false, true] {
                for spectator in [false, true] {
                    let mut hud = hud.clone();
                    if spectator {
                        hud.health = None;
                        hud.armour = None;
                        hud.ammo = None;
                        hud.spectating = Some(
                            "SPECTATING - following a_long_name  TAB next player  F free camera"
                                .into(),
                        );
                    }
                    layer.clear();
                    in_game(&mut layer, size, &hud, with_debug.then_some(&debug));
                    let bad = overlapping(&layer, size);
                    assert!(bad.is_empty(), "{size:?} debug {with_debug}: {bad:#?}");
                    let names: Vec<&str> = layer.element_bounds().iter().map(|(n, _)| *n).collect();
                    assert!(names.contains(&"crosshair") && names.contains(&"message"));
                    assert_eq!(names.contains(&"overlay"), with_debug);
                    assert_eq!(names.contains(&"dead"), !spectator);
                }
            }
        }
    }

    #[test]
    fn long_texts_are_cut_to_fit() {
        assert_eq!(fit("short", 100.0, 1.0), "short");
        let cut = fit("a line far too long for its box", 60.0, 1.0);
        assert_eq!(cut.chars().count(), 10);
        assert!(cut.ends_with("..."));
        assert_eq!(fit("abc", 0.0, 1.0), "");
    }

    #[test]
    fn every_screen_draws_something_and_in_game_draws_no_screen() {
        let screens = [
            Screen::Connecting {
                server: "127.0.0.1:4433".into(),
                attempt: 2,
                stage: 0,
                elapsed: Duration::from_millis(1500),
            },
            Screen::Loading {
                map: "arena.glb".into(),
                stage: 2,
            },
            Screen::Reconnecting {
                attempt: 3,
                remaining: Duration::from_millis(700),
                last: "timed out".into(),
            },
            Screen::Disconnected {
                reason: "kicked by the operator: spamming".into(),
            },
        ];
        for s in &screens {
            let mut l = HudLayer::new();
            screen(&mut l, (640, 360), s);
            assert!(l.quads().len() > 10, "{s:?}");
        }
        let mut l = HudLayer::new();
        screen(&mut l, (640, 360), &Screen::InGame);
        assert!(l.is_empty());
    }

    #[test]
    fn the_progress_bar_grows_with_the_stage() {
        let bar = |stage| {
            let mut l = HudLayer::new();
            screen(
                &mut l,
                (640, 360),
                &Screen::Loading {
                    map: "m".into(),
                    stage,
                },
            );
            // The accent quad is the filled part; its width is axis_x[0].
            l.quads()
                .iter()
                .find(|q| q.color == ACCENT)
                .map(|q| q.axis_x[0])
                .unwrap()
        };
        assert!(bar(1) < bar(2) && bar(2) < bar(3));
    }

    #[test]
    fn the_hud_shows_what_it_is_given() {
        let mut hud = HudState {
            health: Some((30.0, 100.0)),
            ammo: Some((0, 30)),
            alive: true,
            mouse_captured: true,
            ..Default::default()
        };
        let mut plain = HudLayer::new();
        in_game(&mut plain, (640, 360), &hud, None);
        hud.push_message(1.0, "bot 2 fragged player".into());
        hud.match_line = Some("first to 10 frags".into());
        let mut more = HudLayer::new();
        in_game(&mut more, (640, 360), &hud, None);
        assert!(more.quads().len() > plain.quads().len() + 20);
        // Low health and an empty magazine are drawn in the warning colour.
        assert!(plain.quads().iter().any(|q| q.color == WARN));
        hud.expire(1.0 + MESSAGE_SECONDS);
        assert!(hud.messages.is_empty());
        let mut with_debug = HudLayer::new();
        let stats = DebugStats {
            gpu_passes: vec![("gbuffer", 1.5), ("light", 2.0)],
            ..Default::default()
        };
        in_game(&mut with_debug, (640, 360), &hud, Some(&stats));
        assert!(with_debug.quads().len() > plain.quads().len());
        let lines = overlay_lines(&stats);
        assert!(lines.iter().any(|l| l.contains("gpu 3.50 ms")), "{lines:?}");
        assert!(lines.iter().any(|l| l == "predict off"), "{lines:?}");
        let predicting = DebugStats {
            prediction: Some(PredictionLine {
                error_mm: 0.4,
                corrections_per_s: 2.0,
                replayed: 7,
                offset_mm: 12.0,
            }),
            ..Default::default()
        };
        let lines = overlay_lines(&predicting);
        assert!(
            lines
                .iter()
                .any(|l| l.contains("err 0.4 mm") && l.contains("replay 7")),
            "{lines:?}"
        );
    }

    #[test]
    fn wrapping_keeps_words_whole() {
        assert_eq!(
            wrap("server shutting down in 5 s: maintenance", 16),
            vec!["server shutting", "down in 5 s:", "maintenance"]
        );
    }
}

/// What the demo timeline shows.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoLine<'a> {
    pub source: String,
    pub tick: f64,
    pub first: u32,
    pub last: u32,
    pub tick_rate: u32,
    pub keyframes: &'a [u32],
    pub speed: f64,
    pub paused: bool,
    pub following: Option<String>,
    pub marked: Option<String>,
    pub entities: usize,
}

/// Demo playback's HUD: the timeline (played part, keyframe ticks, the cursor), the time and
/// speed, who is followed, the marked body, and the keys.
pub fn demo(layer: &mut HudLayer, size: (u32, u32), d: &DemoLine<'_>) {
    let (w, h) = (size.0 as f32, size.1 as f32);
    let k = scale_for(w);
    let rate = f64::from(d.tick_rate.max(1));
    let span = f64::from(d.last.saturating_sub(d.first)).max(1.0);
    let frac = ((d.tick - f64::from(d.first)) / span).clamp(0.0, 1.0) as f32;
    let (x0, bar_w) = (20.0 * k, w - 40.0 * k);
    let y = h - 34.0 * k;
    layer.rect(
        x0 - 6.0 * k,
        y - 22.0 * k,
        bar_w + 12.0 * k,
        44.0 * k,
        PANEL,
    );
    layer.rect(x0, y, bar_w, 4.0 * k, DIM);
    layer.rect(x0, y, bar_w * frac, 4.0 * k, ACCENT);
    for &kf in d.keyframes {
        let f = ((f64::from(kf) - f64::from(d.first)) / span).clamp(0.0, 1.0) as f32;
        layer.rect(
            x0 + bar_w * f - 0.5 * k,
            y - 3.0 * k,
            k.max(1.0),
            10.0 * k,
            WHITE,
        );
    }
    layer.rect(
        x0 + bar_w * frac - 2.0 * k,
        y - 6.0 * k,
        4.0 * k,
        16.0 * k,
        WARN,
    );
    let secs = |t: f64| (t - f64::from(d.first)) / rate;
    let state = if d.paused { "PAUSED" } else { "PLAYING" };
    layer.text(
        x0,
        y - 18.0 * k,
        k,
        WHITE,
        &format!(
            "{state} {:.2}x  {:.1} / {:.1} s  tick {:.0}  {} entities",
            d.speed,
            secs(d.tick),
            secs(f64::from(d.last)),
            d.tick,
            d.entities
        ),
    );
    let who = match &d.following {
        Some(n) => format!("following {n}"),
        None => "free camera".to_string(),
    };
    let tw = HudLayer::text_width(&who, k);
    layer.text(w - tw - x0, y - 18.0 * k, k, ACCENT, &who);
    layer.rect(6.0 * k, 6.0 * k, w - 12.0 * k, 18.0 * k, PANEL);
    layer.text(10.0 * k, 9.0 * k, k, DIM, &format!("DEMO {}", d.source));
    if let Some(m) = &d.marked {
        let text = format!("MARKED {m}");
        let tw = HudLayer::text_width(&text, k);
        layer.text(w - tw - 10.0 * k, 9.0 * k, k, WARN, &text);
    }
    layer.text(
        10.0 * k,
        28.0 * k,
        k,
        DIM,
        "SPACE pause  BRACKETS speed  LEFT RIGHT 10 s  PGUP PGDN keyframe  TAB follow  F free",
    );
}
