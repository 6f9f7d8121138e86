//! Authoritative server: the deterministic simulation (`sim`), local input bots, and the
//! real-time tick bookkeeping the binary drives it with. The network shell arrives with the
//! protocol issue.
pub mod bots;
pub mod sim;
pub mod tick;
