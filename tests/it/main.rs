//! The workspace's end-to-end tests, in one test binary (one link instead of one per file):
//! each module runs the binary, the third-party writers and readers (`tests/interop/*.py`) or
//! the libraries at the process boundary. `cargo test --test it MODULE::` runs one module.

mod common;

mod adversarial;
mod analyze;
mod annotated;
mod audit;
mod bad_input;
mod browser;
mod cli;
mod config;
mod contracts;
mod counterfactual;
mod evidence;
mod interop;
mod mcap_conformance;
mod neural;
mod neural_drive;
mod openpilot;
mod profiles;
mod ray_audit;
mod real_bags;
mod reliability;
mod replay_timing;
mod reports;
mod rlog;
mod sim_fixtures;
mod verdict;
