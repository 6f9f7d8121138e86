//! Authoritative server: the dedicated-server shell around the shared simulation (`engine-sim`):
//! replication of the world to clients (`replication`, no I/O), the network side (`net`:
//! sessions and the host without sockets, then the quinn shell) and operations (`ops`). The soak
//! harness is its own crate (`soak/`, `engine-soak`), so the server does not link the client's
//! network layer.
pub mod heap;
pub mod net;
pub mod ops;
pub mod replication;
