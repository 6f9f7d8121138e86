//! Authoritative server: the deterministic simulation (`sim`) and, later, the network shell.
pub mod sim;
