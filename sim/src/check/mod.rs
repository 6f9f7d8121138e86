//! Checks over a running world, for soak tests: the physics invariants (`invariants`) and bot
//! scripts' expectations (`expect`), judged tick by tick on the authoritative world. Pure and
//! deterministic like the rest of the sim: the checker's state is saved in soak reproduction
//! files, so a replay judges the same ticks the same way. The soak harness (`engine-soak`) and
//! the server's soak mode (`server --soak-invariants`) both run them.

pub mod expect;
pub mod invariants;
pub mod void_map;
