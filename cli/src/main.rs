//! `alc-forensics`: the command-line front end. Argument parsing, validated configuration and
//! output formatting only; every analysis lives in the library crates.
//!
//! Exit codes: 0 success; 1 a policy failure (`audit`); 2 a usage error or an input that cannot
//! be read; 3 an internal error. A closed stdout (broken pipe) exits 0.

mod analyze_cmd;
mod args;
mod exit;
mod inspect_cmd;
mod simulate_cmd;

use args::{Cli, Command};
use clap::FromArgMatches;
use std::process::ExitCode;

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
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
        Command::Audit(a) => analyze_cmd::run_audit_cmd(&a),
        Command::Simulate(a) => simulate_cmd::run(&a),
        Command::Config(a) => analyze_cmd::run_config(&a),
        Command::Completions(a) => args::completions(a.shell),
    };
    exit::finish(result)
}
