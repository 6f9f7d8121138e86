//! Authoritative server: the deterministic simulation (`sim`), local input bots, the real-time
//! tick bookkeeping (`tick`), replication of the world to clients (`replication`, no I/O) and
//! the network side (`net`: sessions and the host without sockets, then the quinn shell).
pub mod bots;
pub mod heap;
pub mod net;
pub mod ops;
pub mod replication;
pub mod sim;
pub mod soak;
pub mod tick;
