//! `server`: the dedicated server binary. It serves (configuration from flags over
//! `server.toml` over the defaults; `--print-default-config` prints them). The work is in
//! `engine_server::ops::serve`; this file parses flags and maps results to exit codes. The soak
//! test is the `soak` binary of `engine-soak`.

use std::process::ExitCode;

use clap::Parser;
use engine_server::heap;
use engine_server::ops::config::default_config_toml;
use engine_server::ops::serve::{self, RunFlags};

/// The system allocator with a count of live bytes (`engine_server::heap`): the
/// `engine_heap_bytes` metric reads it.
#[global_allocator]
static ALLOCATOR: cap::Cap<std::alloc::System> = cap::Cap::new(std::alloc::System, usize::MAX);

fn live_heap_bytes() -> usize {
    ALLOCATOR.allocated()
}

#[derive(Debug, Parser)]
#[command(name = "server", about = "Authoritative dedicated server (QUIC)")]
struct Args {
    /// Print the default configuration (a commented server.toml) and exit.
    #[arg(long)]
    print_default_config: bool,
    #[command(flatten)]
    run: RunFlags,
}

#[allow(
    clippy::print_stdout,
    reason = "the default configuration is the output of --print-default-config"
)]
fn main() -> ExitCode {
    heap::set_probe(live_heap_bytes);
    let args = Args::parse();
    if args.print_default_config {
        print!("{}", default_config_toml());
        return ExitCode::SUCCESS;
    }
    match serve::serve(&args.run) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("server: {e:#}");
            ExitCode::from(2)
        }
    }
}
