//! Simulation: closed-loop highway drives with the original OpenPilot lane centering in the
//! loop, benign or under a DRP-style attack, on synthetic roads or a recorded comma2k19 trace,
//! written as canonical MCAP logs.
//!
//! ```no_run
//! use alc_sim::{simulate_to_log, AttackSide, DrpAttack, SimConfig};
//! use alc_ingest::WireEncoding;
//!
//! let cfg = SimConfig { attack: Some(DrpAttack::new(AttackSide::Left, 40.0, 38.0, 1.0)), seed: 7, ..Default::default() };
//! let summary = simulate_to_log(&cfg, "attacked.mcap".as_ref(), WireEncoding::Json)?;
//! assert!(summary.first_departure.is_some());
//! # Ok::<(), alc_sim::SimError>(())
//! ```

mod attack;
pub mod comma2k19;
mod error;
pub mod intent;
mod perception;
pub mod render;
mod rng;
mod settings;
mod sim;
mod texture;

pub use attack::{AttackSide, DrpAttack, DrpEffect, smoothstep};
pub use error::SimError;
pub use perception::{CameraPose, ChangePath, FrameTruth, LaneView, PerceptionParams, SyntheticPerception};
pub use rng::Rng;
pub use settings::{AttackKind, PerceptionKind, SimulateSettings};
pub use sim::{
    NeuralPerception, PERCEPTION_LATENCY_S, RoadSpec, SimConfig, SimFrame, SimSummary, T0, patch_in_view, provenance,
    run, scene_of, simulate_to_log, topics,
};
pub use texture::{PAINT_BRIGHTNESS, PatchTexture, TextureInfo};
