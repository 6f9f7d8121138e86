//! `soak`: the soak harness's binary. `soak run …` runs the scripted soak test against an
//! in-process server (prints a summary, writes a JSON report, exits 1 when a threshold is
//! broken); `soak replay FILE` replays a soak's reproduction file (exits 0 when the recorded
//! violation reproduces); `soak resume-report LOG` rebuilds a report from a soak's rolling
//! log. The work is in `engine_soak::run`; this file parses flags, installs
//! the counting allocator and maps results to exit codes.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use engine_server::heap;
use engine_server::ops::config::LogFormat;
use engine_server::ops::serve;
use engine_soak::run::{ReplayArgs, ResumeArgs, SoakArgs, replay_file, resume_report, soak};

/// The system allocator with a count of live bytes (`engine_server::heap`): the soak's memory
/// check reads it.
#[global_allocator]
static ALLOCATOR: cap::Cap<std::alloc::System> = cap::Cap::new(std::alloc::System, usize::MAX);

fn live_heap_bytes() -> usize {
    ALLOCATOR.allocated()
}

#[derive(Debug, Parser)]
#[command(name = "soak", about = "Soak tests of the authoritative server")]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
#[allow(
    clippy::large_enum_variant,
    reason = "parsed once per process; boxing would only complicate clap's derive"
)]
enum Command {
    /// Soak test: an in-process server and N scripted bots over loopback QUIC; prints a
    /// summary, writes a JSON report, exits 1 when a threshold is broken.
    Run(SoakArgs),
    /// Replay a soak's reproduction file; exits 0 when the recorded violation reproduces.
    Replay(ReplayArgs),
    /// Rebuild a soak's report (JSON, HTML) from its rolling log, e.g. after the run was
    /// killed; prints the summary, exits 1 when the run failed or was cut short.
    ResumeReport(ResumeArgs),
}

#[allow(clippy::print_stdout, reason = "reports are the commands' output")]
fn main() -> ExitCode {
    heap::set_probe(live_heap_bytes);
    let args = Args::parse();
    let result = match &args.command {
        Command::Run(s) => {
            serve::init_logging(LogFormat::Text, "warn");
            soak(s).map(|report| {
                print!("{}", report.summary());
                if report.passed() {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::FAILURE
                }
            })
        }
        Command::ResumeReport(r) => {
            serve::init_logging(LogFormat::Text, "warn");
            resume_report(r).map(|rebuilt| {
                print!("{}", rebuilt.report.summary());
                if rebuilt.report.passed() {
                    ExitCode::SUCCESS
                } else {
                    ExitCode::FAILURE
                }
            })
        }
        Command::Replay(r) => replay_file(r).map(|(text, reproduced)| {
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
            eprintln!("soak: {e:#}");
            ExitCode::from(2)
        }
    }
}
