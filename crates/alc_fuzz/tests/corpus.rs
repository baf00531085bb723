//! Replays every committed fuzz input (the seed corpora in `fuzz/corpus/<target>/` and the
//! inputs that once crashed a target, `fuzz/regressions/<target>/`) through its entry point, on
//! stable: an input that panics fails this test, so a fixed crash cannot come back unnoticed.

use std::path::{Path, PathBuf};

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

#[test]
fn every_target_has_a_seed_corpus_and_survives_it() {
    for (name, target) in alc_fuzz::TARGETS {
        let corpus = inputs(&fuzz_dir().join("corpus").join(name));
        assert!(corpus.len() >= 2, "fuzz/corpus/{name}/ has {} seeds", corpus.len());
        let regressions = inputs(&fuzz_dir().join("regressions").join(name));
        for input in corpus.iter().chain(&regressions) {
            let data = std::fs::read(input).unwrap_or_else(|e| panic!("{}: {e}", input.display()));
            target(&data);
        }
    }
}

#[test]
fn every_target_has_a_cargo_fuzz_binary() {
    let manifest = std::fs::read_to_string(fuzz_dir().join("Cargo.toml")).expect("fuzz/Cargo.toml");
    for (name, _) in alc_fuzz::TARGETS {
        assert!(manifest.contains(&format!("name = \"{name}\"")), "fuzz/Cargo.toml has no [[bin]] `{name}`");
        let src = std::fs::read_to_string(fuzz_dir().join("fuzz_targets").join(format!("{name}.rs"))).expect("target source");
        assert!(src.contains(&format!("alc_fuzz::{name}(data)")), "fuzz_targets/{name}.rs does not call alc_fuzz::{name}");
    }
}
