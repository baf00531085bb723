//! Strings a report must keep exactly even where they are not text: a file name on Linux is
//! any bytes but `/` and NUL, and JSON strings are Unicode. report.json and inspect's JSON
//! record such a path twice: its display form (invalid bytes as U+FFFD) for people, and its
//! bytes in base64 for tools, present only when the display form loses something.
//!
//! ```
//! use std::path::Path;
//! use alc_core::lossless;
//! assert_eq!(lossless::path_base64(Path::new("drive.mcap")), None);
//! let p = Path::new("/logs/drive.mcap");
//! assert_eq!(lossless::path_from(&lossless::display(p), None), p);
//! ```

use std::path::{Path, PathBuf};

use base64::Engine as _;

/// The display form: the path as text, each invalid byte sequence as U+FFFD.
pub fn display(p: &Path) -> String {
    p.to_string_lossy().into_owned()
}

/// The path's bytes in standard base64, when [`display`] does not hold them exactly.
pub fn path_base64(p: &Path) -> Option<String> {
    if p.to_str().is_some() {
        return None;
    }
    Some(base64::engine::general_purpose::STANDARD.encode(p.as_os_str().as_encoded_bytes()))
}

/// The path a (display, base64) pair records: the bytes where they are kept (and decode), the
/// display form otherwise.
pub fn path_from(display: &str, base64: Option<&str>) -> PathBuf {
    #[cfg(unix)]
    if let Some(bytes) = base64.and_then(|b| base64::engine::general_purpose::STANDARD.decode(b).ok()) {
        use std::os::unix::ffi::OsStringExt as _;
        return PathBuf::from(std::ffi::OsString::from_vec(bytes));
    }
    #[cfg(not(unix))]
    let _ = base64;
    PathBuf::from(display)
}

#[cfg(all(test, unix))]
mod tests {
    use super::*;
    use std::os::unix::ffi::OsStrExt as _;

    #[test]
    fn a_name_that_is_not_utf8_round_trips_through_its_base64() {
        let p = Path::new(std::ffi::OsStr::from_bytes(b"/logs/bad\xff\xfename.mcap"));
        let d = display(p);
        assert_eq!(d, "/logs/bad\u{fffd}\u{fffd}name.mcap");
        let b = path_base64(p).expect("kept");
        assert_eq!(b, "L2xvZ3MvYmFk//5uYW1lLm1jYXA=");
        assert_eq!(path_from(&d, Some(&b)), p);
        assert_ne!(path_from(&d, None), p, "the display form alone loses the bytes");
        assert_eq!(path_base64(Path::new("/logs/ok ü.mcap")), None);
    }
}
