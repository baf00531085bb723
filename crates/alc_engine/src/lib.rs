//! The closed-loop engine of alc-forensics, written once: plant (OpenPilot's vehicle model,
//! RK4 at 100 Hz), steering actuator (delay, rate limit), the 20 Hz/100 Hz clock, a lateral
//! stack (OpenPilot, or any mitigated pipeline) and the longitudinal side (the cruise profile,
//! or Algorithm 1's speed reference tracked by the PID). The simulator and every replay are
//! drivers of [`Engine`] that differ only in where their perception frames come from.
//!
//! [`Pipeline`] is the registry of every stack by name.
//!
//! ```
//! use alc_control::{PlantModel, PlantState, VehicleParams};
//! use alc_core::{LaneLine, LanePerception, TimeNs};
//! use alc_engine::{Engine, LoopConfig, Pipeline, Start, FRAME_S};
//! use alc_plan::MitigationConfig;
//!
//! let line = |y: f32| LaneLine { y_m: vec![y; 50], std_m: vec![0.1; 50], prob: 0.95, model_std_m: vec![] };
//! // The lanes as seen from a car 0.4 m left of the centre of a straight road.
//! let frame = LanePerception { x_m: (0..50).map(|i| i as f32 * 2.0).collect(), left: line(1.4), right: line(-2.2), path: line(-0.4), ..Default::default() };
//! let stack = Pipeline::MITIGATED.stack(&MitigationConfig::paper());
//! let start = Start { state: PlantState { y_m: 0.4, ..PlantState::default() }, steer_angle_rad: 0.0, speed_mps: 25.0 };
//! let mut engine = Engine::new(&stack, VehicleParams::rav4(), LoopConfig::default(), start);
//! let step = engine.step(TimeNs(0), Some(&frame), &|_| 25.0);
//! assert!(step.decision.mpc_status.is_ok() && step.decision.steer_cmd_rad < 0.0, "steers right, towards the centre");
//! assert!((engine.pose().x_m - 25.0 * FRAME_S).abs() < 1e-6);
//! ```

mod clock;
mod engine;
mod error;
mod pipeline;
mod stack;
#[cfg(test)]
mod test_probe;

pub use clock::{FRAME_NS, FRAME_S, PLANT_NS, PLANT_S, TICKS_PER_FRAME, tick_start};
pub use engine::{Engine, EngineStep, LoopConfig, Start};
pub use error::UnknownPipeline;
pub use pipeline::{DEFS, Pipeline, PipelineDef, Role, StackKind, describe};
pub use stack::{Decision, Lateral, Stack};
