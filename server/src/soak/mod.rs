//! Scripted soak testing of the physics loop: invariant checks on the authoritative world
//! (`invariants`), reproduction files that replay a violation deterministically (`repro`), and
//! the bot script language (`script`).

pub mod impair;
pub mod invariants;
pub mod report;
pub mod repro;
pub mod run;
pub mod script;
