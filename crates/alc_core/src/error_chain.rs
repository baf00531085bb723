//! An error and its causes on one line, for messages that must carry them as text (a
//! diagnostic's message, a summary table's `error` column).

use std::fmt::Write as _;

/// `error: cause: cause…`, walking `source()`.
pub fn error_chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(c) = src {
        let _ = write!(s, ": {c}");
        src = c.source();
    }
    s
}

#[cfg(test)]
mod tests {
    #[derive(Debug, thiserror::Error)]
    #[error("cannot read `x.mcap`")]
    struct Outer(#[source] std::io::Error);

    #[test]
    fn every_cause_once() {
        let e = Outer(std::io::Error::other("disk on fire"));
        assert_eq!(super::error_chain(&e), "cannot read `x.mcap`: disk on fire");
    }
}
