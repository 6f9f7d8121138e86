//! The network side of the server. Sans-I/O parts first: `session` (one connection's protocol
//! state machine), `input` (validation of a client's input datagrams) and `host` (the world plus
//! every connection, driven by `handle_*` / `step` / `poll_transmit`). Then the I/O shell:
//! `limits` (connection caps, handshake and traffic rate limits, sans-I/O), `tls` (certificate
//! identity and rustls/quinn configuration), `endpoint` (tokio + quinn: accepts connections
//! and moves bytes between them and the host), `slow_ticks` (what the loop logs of its slowest
//! ticks, sans-I/O) and `run` (the real-time tick loop the `server` binary and the tests start).
pub mod demo_file;
pub mod endpoint;
pub mod host;
pub mod input;
pub mod limits;
pub mod run;
pub mod session;
pub mod slow_ticks;
pub mod tls;
