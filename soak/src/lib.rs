//! The soak harness (`engine-soak`, floor 4: it uses the server and the client network layer,
//! nothing uses it): an in-process server and N headless bots over loopback QUIC (`run`), the
//! impairment relay (`impair`), invariant checks on the authoritative world (`invariants`),
//! reproduction files that replay a violation deterministically (`repro`), the bot script
//! language (`script`) and its expectations (`expect`), the judged report (`report`) and the generated void map
//! (`void_map`). The `soak` binary (`main.rs`) runs it.

pub mod expect;
pub mod html;
pub mod impair;
pub mod invariants;
pub mod log;
pub mod report;
pub mod repro;
pub mod run;
pub mod script;
pub mod void_map;
