//! The deterministic simulation shared by the server (which runs it authoritatively) and the
//! client (which predicts its own player with the same code): no clock, no sockets, no hash-map
//! iteration order in results.
//!
//! `world::World` is the core (scene + physics and logic modules + tick + random numbers, one
//! file per phase under `world/`); `command` what enters it; `scene` the entity database;
//! `render_socket`, `physics_socket` and `logic` the three sockets (`logic`'s `behaviours!` list
//! declares the entity types); `physics` the collision library the physics module
//! (`world/physics.rs`) is built on.
pub mod bots;
pub mod check;
pub mod column_sort;
pub mod command;
pub mod config;
pub mod error;
pub mod events;
pub mod index;
pub mod lagcomp;
pub mod logic;
pub mod map;
pub mod movement;
pub mod physics;
pub mod physics_socket;
pub mod render_socket;
pub mod rng;
pub mod scene;
pub mod tick;
pub mod world;
