//! The client's network layer without rendering, shared by the rendering client and the soak
//! harness (`engine-soak`): `net` (the sans-I/O session, clock, interpolation, certificate pinning
//! and the tokio + quinn connection with reconnect) and `bot` (headless bot players driven by a
//! built-in script or by an external driver). Never depends on the server crate.
pub mod bot;
pub mod demo;
pub mod net;
pub mod predict;
