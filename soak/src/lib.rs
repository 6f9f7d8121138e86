//! The soak harness (`engine-soak`, floor 4: it uses the server and the client network layer,
//! nothing uses it): an in-process server, or a running one (`--target`), and N headless bots
//! over QUIC (`run`), the impairment relay (`impair`), reproduction files that replay a
//! violation deterministically (`repro`), the bot script language (`script`), the judged
//! report (`report`, `html`) and the rolling log (`log`). The checks themselves — physics
//! invariants, scripts' expectations, the generated void map — are the sim's
//! (`engine_sim::check`), so the server's soak mode runs the same ones; they are re-exported
//! here. The `soak` binary (`main.rs`) runs it.

pub use engine_sim::check::{expect, invariants, void_map};

pub mod html;
pub mod impair;
pub mod log;
pub mod remote;
pub mod report;
pub mod repro;
pub mod run;
pub mod script;
