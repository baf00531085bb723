//! The adversarial side of alc-forensics: a dirty road patch optimised white-box against the
//! committed lane network, the way DRP (Sato et al., USENIX Security 2021) optimised theirs
//! against OpenPilot's, so that the detection and mitigation can be measured on an attack that
//! fools *this* network rather than on a hand-written effect model.
//!
//! The patch is a texture drawn by the project's own renderer (`alc_sim::render`), linear in
//! the texture; the network's gradient comes from its committed weights
//! (`alc_perceive::LaneNet`); the objective is OpenPilot's desired path ([`objective`]); the
//! loop re-simulates the drive with the patch between optimisation rounds ([`optimise`]).
//!
//! ```no_run
//! use alc_attack::{optimise, OptimiseConfig};
//! use alc_sim::AttackSide;
//!
//! let cfg = OptimiseConfig::new("fixtures/model/lane_mlp.onnx".into(), AttackSide::Left, 0.5);
//! let out = optimise(&cfg, |it| eprintln!("round {}: drive max |offset| {:?} m", it.outer, it.drive_max_abs_offset_m))?;
//! std::fs::write("patch.png", out.texture.to_png(0).expect("encodes")).expect("writes");
//! # Ok::<(), alc_attack::AttackError>(())
//! ```

mod error;
pub mod objective;
mod optimise;
pub mod patches;

pub use error::AttackError;
pub use objective::{EVAL_X_M, FrameObjective, Stealth, frame_objective, view_objective};
pub use optimise::{Attacker, Iteration, OptimiseConfig, Optimised, optimise};
