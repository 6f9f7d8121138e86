//! `server`: the dedicated server binary. With no subcommand it serves (configuration from
//! flags over `server.toml` over the defaults; `--print-default-config` prints them); `server
//! soak …` runs the scripted soak test against an in-process server; `server replay FILE`
//! replays a soak's reproduction file. The work is in `engine_server::ops::serve` and
//! `engine_server::soak::run`; this file parses flags and maps results to exit codes.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use engine_server::heap;
use engine_server::ops::config::default_config_toml;
use engine_server::ops::serve::{self, RunFlags};
use engine_server::soak::run::{ReplayArgs, SoakArgs, replay_file, soak};

/// The system allocator with a count of live bytes (`engine_server::heap`): the soak's memory
/// check and the `engine_heap_bytes` metric read it.
#[global_allocator]
static ALLOCATOR: cap::Cap<std::alloc::System> = cap::Cap::new(std::alloc::System, usize::MAX);

fn live_heap_bytes() -> usize {
    ALLOCATOR.allocated()
}

#[derive(Debug, Parser)]
#[command(name = "server", about = "Authoritative dedicated server (QUIC)")]
struct Args {
    #[command(subcommand)]
    command: Option<Command>,
    /// Print the default configuration (a commented server.toml) and exit.
    #[arg(long)]
    print_default_config: bool,
    #[command(flatten)]
    run: RunFlags,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Soak test: an in-process server and N scripted bots over loopback QUIC; prints a
    /// summary, writes a JSON report, exits 1 when a threshold is broken.
    Soak(SoakArgs),
    /// Replay a soak's reproduction file; exits 0 when the recorded violation reproduces.
    Replay(ReplayArgs),
}

#[allow(
    clippy::print_stdout,
    reason = "reports and defaults are the commands' output"
)]
fn main() -> ExitCode {
    heap::set_probe(live_heap_bytes);
    let args = Args::parse();
    if args.print_default_config {
        print!("{}", default_config_toml());
        return ExitCode::SUCCESS;
    }
    let result = match &args.command {
        None => serve::serve(&args.run).map(|()| ExitCode::SUCCESS),
        Some(Command::Soak(s)) => {
            serve::init_logging(engine_server::ops::config::LogFormat::Text, "warn");
            soak(s).map(|report| {
                print!("{}", report.summary());
                if report.passed() {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::FAILURE
                }
            })
        }
        Some(Command::Replay(r)) => replay_file(r).map(|(text, reproduced)| {
            print!("{text}");
            if reproduced {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            }
        }),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("server: {e:#}");
            ExitCode::from(2)
        }
    }
}
