//! What the server's process tests share: running the binary (`process`) and the fake Agones
//! SDK sidecar (`fake_sdk`).
pub mod fake_sdk;
pub mod process;
