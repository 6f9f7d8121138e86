//! The client's network layer (no rendering): `session` (the connection as a sans-I/O state
//! machine), `clock` (server-tick estimate and arrival jitter), `interp` (snapshot buffer and
//! interpolation with extrapolation and a stale flag), `tls` (certificate pinning and the local
//! fingerprint lookup) and `connection` (the tokio + quinn shell with reconnect and backoff).
pub mod clock;
pub mod connection;
pub mod interp;
pub mod session;
pub mod tls;

pub use connection::{Backoff, ConnectConfig, ConnectError, ConnectionStatus, NetClient};
pub use interp::{InterpConfig, InterpolatedEntity};
pub use session::{ClientEvent, ClientSession, ClientStats, SessionConfig};
