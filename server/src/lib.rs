//! Authoritative server: the dedicated-server shell around the shared simulation (`engine-sim`):
//! replication of the world to clients (`replication`, no I/O), the network side (`net`:
//! sessions and the host without sockets, then the quinn shell), operations (`ops`) and soak
//! testing (`soak`).
pub mod heap;
pub mod net;
pub mod ops;
pub mod replication;
pub mod soak;
