//! Replays every committed fuzz input (the seed corpora in `fuzz/corpus/<target>/` and the
//! inputs that once crashed a target, `fuzz/regressions/<target>/`) through its entry point, on
//! stable. As under libFuzzer, any panic counts — also one a reader catches (the ROS 1 reader
//! guards the `rosbag` crate with `catch_unwind`, but a panic there is still a bug) — so a fixed
//! crash cannot come back unnoticed.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, Once};

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz")
}

fn inputs(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = match std::fs::read_dir(dir) {
        Ok(rd) => rd.filter_map(Result::ok).map(|e| e.path()).filter(|p| p.is_file()).collect(),
        Err(_) => Vec::new(),
    };
    files.sort();
    files
}

static PANICS: AtomicUsize = AtomicUsize::new(0);
/// One input at a time: the panic count is process-wide.
static SERIAL: Mutex<()> = Mutex::new(());

fn count_panics() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let default = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            PANICS.fetch_add(1, Ordering::SeqCst);
            default(info);
        }));
    });
}

/// Runs `input` through target `name`; panics (failing the test) when it panicked anywhere.
fn survives(name: &str, input: &Path) {
    count_panics();
    let _one = SERIAL.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let (_, target) =
        alc_fuzz::targets().into_iter().find(|(n, _)| *n == name).unwrap_or_else(|| panic!("no target `{name}`"));
    let data = std::fs::read(input).unwrap_or_else(|e| panic!("{}: {e}", input.display()));
    let before = PANICS.load(Ordering::SeqCst);
    let outcome = std::panic::catch_unwind(|| target.run(&data));
    let panics = PANICS.load(Ordering::SeqCst) - before;
    assert!(outcome.is_ok() && panics == 0, "{name}: {} panicked ({panics} panics)", input.display());
}

#[test]
fn every_target_has_a_seed_corpus_and_survives_it() {
    for (name, _) in alc_fuzz::targets() {
        let corpus = inputs(&fuzz_dir().join("corpus").join(name));
        assert!(corpus.len() >= 2, "fuzz/corpus/{name}/ has {} seeds", corpus.len());
        for input in corpus.iter().chain(&inputs(&fuzz_dir().join("regressions").join(name))) {
            survives(name, input);
        }
    }
}

#[test]
fn every_target_has_a_cargo_fuzz_binary() {
    let manifest = std::fs::read_to_string(fuzz_dir().join("Cargo.toml")).expect("fuzz/Cargo.toml");
    for (name, _) in alc_fuzz::targets() {
        assert!(manifest.contains(&format!("name = \"{name}\"")), "fuzz/Cargo.toml has no [[bin]] `{name}`");
        let src =
            std::fs::read_to_string(fuzz_dir().join("fuzz_targets").join(format!("{name}.rs"))).expect("target source");
        assert!(
            src.contains(&format!("alc_fuzz::run(\"{name}\", data)")),
            "fuzz_targets/{name}.rs does not call alc_fuzz::run(\"{name}\", …)"
        );
    }
}

// The crashes the campaign found (docs/reliability.md), one test each, named after the bug.

fn regression(target: &str, file: &str) {
    survives(target, &fuzz_dir().join("regressions").join(target).join(file));
}

/// A bag header whose padding is longer than 4 KiB and an index position inside it: the
/// `rosbag` crate slices `data[start..index_pos]` with start > index_pos.
#[test]
fn ros1_index_pos_inside_a_long_bag_header() {
    regression("ros1_bag", "index-pos-inside-a-long-bag-header.bag");
}

/// An MCAP attachment record whose body ends before its CRC: the `mcap` crate's
/// `parse_record` slices `body[header_len..len - 4]` with len - 4 < header_len. (Found by the
/// `db3` target: the mutated file had become an MCAP.)
#[test]
fn mcap_attachment_shorter_than_its_header() {
    regression("db3", "mcap-attachment-shorter-than-its-header.mcap");
}

/// A chunk index pointing at a message index whose record length is near 2⁶⁴: `offset + 9 +
/// len` overflowed in the end-of-file check of the indexed read (a panic with overflow checks;
/// in a release build the wrapped sum passed the check and only the record-length limit stood
/// between it and a huge allocation).
#[test]
fn mcap_record_length_overflowing_the_end_of_file_check() {
    regression("mcap", "message-index-offset-overflows.mcap");
}
