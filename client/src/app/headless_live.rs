//! `client --headless --connect ADDR`: joins a server as a player without a window, renders
//! the game offscreen until it has been in game for the requested number of frames, and writes
//! the last one as a PNG, exactly as the window would show it (HUD included). The same
//! [`HeadlessGame`] lets tests drive a real client against a live server frame by frame.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use super::game::{FrameReport, GameClient, GameError, GameOptions};
use super::input::{Bindings, InputState};
use crate::render::{Backend, Renderer};

/// A game rendered offscreen.
#[derive(Debug)]
pub struct HeadlessGame {
    pub renderer: Renderer,
    pub game: GameClient,
}

impl HeadlessGame {
    /// Opens the headless device of `backend` and starts connecting.
    pub fn connect(
        options: GameOptions,
        backend: Backend,
        size: (u32, u32),
    ) -> Result<Self, GameError> {
        let renderer = Renderer::new_headless(backend, size.0, size.1)?;
        let input = InputState::new(Bindings::default(), 0.12, false);
        let mut game = GameClient::connect(options, input)?;
        // No mouse to capture: no hint to click.
        game.hud.mouse_captured = true;
        Ok(Self { renderer, game })
    }

    pub fn frame(&mut self) -> Result<FrameReport, GameError> {
        self.game.frame(&mut self.renderer)
    }

    /// Renders frames until one is in game, or `timeout` passes (then the last report).
    pub fn until_in_game(&mut self, timeout: Duration) -> Result<FrameReport, GameError> {
        let start = Instant::now();
        loop {
            let report = self.frame()?;
            if report.in_game || start.elapsed() >= timeout {
                return Ok(report);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// One `client --headless --connect` run.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveOptions {
    pub game: GameOptions,
    pub size: (u32, u32),
    /// Frames to render in game before the screenshot.
    pub frames: u32,
    pub screenshot: PathBuf,
    /// Give up when not in game after this long.
    pub timeout: Duration,
    pub backend: Backend,
}

/// What a live headless run did.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveReport {
    pub frames_in_game: u32,
    pub eye: Option<glam::Vec3>,
    pub entities: usize,
}

/// Joins, renders `frames` frames in game, writes the screenshot, leaves.
pub fn run(options: &LiveOptions) -> anyhow::Result<LiveReport> {
    let mut g = HeadlessGame::connect(options.game.clone(), options.backend, options.size)?;
    let first = g.until_in_game(options.timeout)?;
    if !first.in_game {
        let screen = g.game.screen();
        g.game.close();
        anyhow::bail!(
            "not in game after {:.1} s: {screen:?}",
            options.timeout.as_secs_f64()
        );
    }
    let mut last = first;
    let mut frames = 1;
    while frames < options.frames.max(1) {
        last = g.frame()?;
        if last.in_game {
            frames += 1;
        }
    }
    g.renderer
        .read_output()?
        .save(&options.screenshot)
        .map_err(|e| anyhow::anyhow!("writing {}: {e}", options.screenshot.display()))?;
    g.game.close();
    Ok(LiveReport {
        frames_in_game: frames,
        eye: last.eye,
        entities: last.entities,
    })
}
