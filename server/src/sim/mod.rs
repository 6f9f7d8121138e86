//! Deterministic simulation: no clock, no sockets, no hash-map iteration order in results.
pub mod physics;
