//! Operating a dedicated server: configuration (`config`), world checkpoints (`checkpoint`),
//! the admin console grammar (`console`), metrics and health (`metrics`) served over a small
//! HTTP layer (`http`), the Agones SDK integration (`agones`) and the soak mode's invariant
//! checks (`soak_check`). Everything that touches
//! files, sockets or stdin here is shell code; the simulation never sees it.

pub mod agones;
pub mod checkpoint;
pub mod config;
pub mod console;
pub mod http;
pub mod metrics;
pub mod serve;
pub mod shutdown;
pub mod soak_check;
