//! The player's client application: settings (`config`), keys and mouse to commands (`input`),
//! the map, models and effects on the GPU (`world`), what the screen says (`hud`), one player's
//! game over the network (`game`), and the two ways to show it: a window (`window`) and the
//! headless live mode (`headless_live`), which joins a server, renders offscreen and writes a
//! screenshot. `demo` plays a recorded demo through the same world view and renderer; `watch` is the
//! follow / free-fly camera of demos and spectators.

pub mod config;
pub mod demo;
pub mod game;
pub mod headless_live;
pub mod hud;
pub mod input;
pub mod watch;
pub mod window;
pub mod world;
