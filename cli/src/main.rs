//! `alc-forensics`: the command-line front end. Argument parsing, validated configuration and
//! output formatting only; every analysis lives in the library crates.
//!
//! Exit codes: 0 success; 1 a policy failure (`audit`); 2 a usage error or an input that cannot
//! be read; 3 an internal error; 4 (with 1: 5) `audit`: a log unreadable or damaged; 8 an output
//! could not be written; 130/143 `audit` stopped by SIGINT/SIGTERM. A closed stdout (broken
//! pipe) exits 0.

mod analyze_cmd;
mod args;
mod audit_cmd;
mod audit_run;
mod config_cmd;
mod exit;
mod inspect_cmd;
mod settings;
mod simulate_cmd;

use args::{Cli, Command};
use clap::FromArgMatches;
use std::process::ExitCode;

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    // A write past `ulimit -f` fails with EFBIG (a clear error) instead of killing the process.
    let _ = signal_hook::flag::register(
        signal_hook::consts::SIGXFSZ,
        std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false)),
    );
    let cli = match args::command().try_get_matches().and_then(|m| Cli::from_arg_matches(&m)) {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { exit::USAGE } else { exit::OK };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let result = match cli.command {
        Command::Inspect(a) => inspect_cmd::run(&a),
        Command::Analyze(a) => analyze_cmd::run_analyze(&a),
        Command::Audit(a) => audit_cmd::run_audit_cmd(&a),
        Command::Simulate(a) => simulate_cmd::run(&a),
        Command::Config(a) => config_cmd::run_config(&a),
        Command::Completions(a) => args::completions(a.shell),
    };
    exit::finish(result)
}
