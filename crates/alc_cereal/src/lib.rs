//! OpenPilot's log schema, cereal (`../shared/data/cereal/`, commaai/cereal June 2024, MIT), as
//! the Rust readers `capnpc` 0.27 generates from it with Debian's `capnproto` 0.9.2 compiler.
//!
//! The generated modules are committed, so building needs no Cap'n Proto compiler;
//! `tests/drift.rs` regenerates them and fails when they differ (`bash scripts/regen-cereal.sh`
//! writes them anew). Cap'n Proto keeps field ordinals forever and renames retired fields
//! `…DEPRECATED`, so this one schema reads logs from v0.6.6 (2019) to mid-2024.
//!
//! An rlog/qlog file is a concatenation of Cap'n Proto messages (standard segment framing), one
//! `log_capnp::event` each.

// Generated code: not formatted or linted as ours.
#[rustfmt::skip]
#[allow(clippy::all, clippy::pedantic, unused, missing_debug_implementations, non_camel_case_types)]
pub mod car_capnp;
#[rustfmt::skip]
#[allow(clippy::all, clippy::pedantic, unused, missing_debug_implementations, non_camel_case_types)]
pub mod custom_capnp;
#[rustfmt::skip]
#[allow(clippy::all, clippy::pedantic, unused, missing_debug_implementations, non_camel_case_types)]
pub mod legacy_capnp;
#[rustfmt::skip]
#[allow(clippy::all, clippy::pedantic, unused, missing_debug_implementations, non_camel_case_types)]
pub mod log_capnp;
#[rustfmt::skip]
#[allow(clippy::all, clippy::pedantic, unused, missing_debug_implementations, non_camel_case_types)]
pub mod maptile_capnp;

/// The schema files the modules are generated from, in `../shared/data/cereal/`.
pub const SCHEMA_FILES: [&str; 5] = ["car.capnp", "custom.capnp", "legacy.capnp", "log.capnp", "maptile.capnp"];
