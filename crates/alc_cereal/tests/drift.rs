//! The committed generated modules are what `capnpc` makes of the cereal schema in
//! `../shared/data/cereal/` today (the capnp compiler, Debian's `capnproto`, must be on PATH).
//! `ALC_UPDATE_CEREAL=1` writes them anew instead (`bash scripts/regen-cereal.sh`).

use std::path::PathBuf;

#[test]
fn generated_readers_match_the_schema() {
    // At run time: a test binary built in another clone sharing the target dir (CI) keeps that
    // clone's compile-time path.
    let crate_dir = PathBuf::from(std::env::var_os("CARGO_MANIFEST_DIR").expect("cargo test sets CARGO_MANIFEST_DIR"));
    let schema = crate_dir.join("../../../shared/data/cereal");
    assert!(schema.join("log.capnp").is_file(), "the cereal schema is missing: {}", schema.display());
    let out = std::env::temp_dir().join(format!("alc-cereal-drift-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).expect("temp dir");
    let mut cmd = capnpc::CompilerCommand::new();
    cmd.src_prefix(&schema).output_path(&out);
    for f in alc_cereal::SCHEMA_FILES {
        cmd.file(schema.join(f));
    }
    cmd.run().unwrap_or_else(|e| {
        panic!("capnpc failed (is Debian's `capnproto` installed? scripts/setup.sh installs it): {e}")
    });
    let update = std::env::var_os("ALC_UPDATE_CEREAL").is_some();
    let mut stale = Vec::new();
    for f in alc_cereal::SCHEMA_FILES {
        let name = f.replace(".capnp", "_capnp.rs");
        let fresh = std::fs::read(out.join(&name)).expect("generated");
        let committed = crate_dir.join("src").join(&name);
        if update {
            std::fs::write(&committed, &fresh).expect("writes");
        } else if std::fs::read(&committed).ok().as_deref() != Some(fresh.as_slice()) {
            stale.push(name);
        }
    }
    let _ = std::fs::remove_dir_all(&out);
    assert!(stale.is_empty(), "stale generated readers {stale:?}: run `bash scripts/regen-cereal.sh`");
}
