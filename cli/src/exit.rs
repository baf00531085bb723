//! Exit codes and error printing.

use std::process::ExitCode;

pub const OK: u8 = 0;
/// `audit`: a log failed the policy (`--fail-on`, `--fail-if`); every log was read.
pub const POLICY: u8 = 1;
/// `audit`: a log could not be read at all, or is damaged (added to `POLICY`: 5 is both).
pub const UNREADABLE: u8 = 4;
/// A usage error, or an input that cannot be read.
pub const USAGE: u8 = 2;
/// A bug.
pub const INTERNAL: u8 = 3;
/// An output could not be written (disk full, file size limit, read-only or missing
/// permission): nothing partial was left under the output's name.
pub const OUTPUT: u8 = 8;
/// `audit` stopped by SIGINT (128 + 2): the summary of the finished logs is marked incomplete.
pub const INTERRUPTED: u8 = 130;
/// `audit` stopped by SIGTERM (128 + 15).
pub const TERMINATED: u8 = 143;

/// A command's failure with the exit code it maps to.
#[derive(Debug)]
pub struct Failure {
    pub code: u8,
    pub error: anyhow::Error,
}

impl Failure {
    pub fn input(error: impl Into<anyhow::Error>) -> Self {
        Failure { code: USAGE, error: error.into() }
    }

    /// An output that could not be written.
    pub fn output(error: impl Into<anyhow::Error>) -> Self {
        Failure { code: OUTPUT, error: error.into() }
    }
}

impl From<anyhow::Error> for Failure {
    fn from(error: anyhow::Error) -> Self {
        let code = if is_broken_pipe(&error) { OK } else { INTERNAL };
        Failure { code, error }
    }
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| c.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe))
}

/// Prints the error (one line, with its causes) and converts to an exit code.
pub fn finish(result: Result<u8, Failure>) -> ExitCode {
    match result {
        Ok(code) => ExitCode::from(code),
        Err(f) if f.code == OK => ExitCode::from(OK),
        Err(f) => {
            // The message may quote the log (names, bytes): shown inert in the terminal.
            eprintln!("error: {}", alc_core::escape::terminal(&format!("{:#}", f.error)));
            ExitCode::from(f.code)
        }
    }
}
