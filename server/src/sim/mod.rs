//! Deterministic simulation: no clock, no sockets, no hash-map iteration order in results.
//!
//! `world::World` is the core (scene + physics and logic modules + tick + random numbers);
//! `scene` the entity database; `render_socket`, `physics_socket` and `logic` the three sockets;
//! `physics` the collision library the physics module is built on.
pub mod events;
pub mod index;
pub mod logic;
pub mod physics;
pub mod physics_socket;
pub mod render_socket;
pub mod rng;
pub mod scene;
pub mod world;
