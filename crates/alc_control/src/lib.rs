//! Control for alc-forensics: OpenPilot's vehicle model (the plant of every closed loop), the
//! steering actuator (delay and rate limit), the lateral MPC solved with clarabel, the
//! longitudinal PID. The stacks built from them (OpenPilot's, the mitigated one) are
//! `alc_engine`'s.
//!
//! ```
//! use alc_control::{LateralMpc, MpcInput, MpcState, VehicleParams};
//! use alc_core::Cubic;
//!
//! let car = VehicleParams::rav4();
//! let input = MpcInput {
//!     d_poly: Cubic::constant(-0.3), l_poly: Cubic::constant(1.5), r_poly: Cubic::constant(-2.1),
//!     l_prob: 0.9, r_prob: 0.9, lane_width_m: 3.6, speed_mps: 29.0,
//!     curvature_factor: car.curvature_factor(29.0), x0: MpcState::default(),
//! };
//! let sol = LateralMpc::default().solve(&input);
//! assert!(sol.status.is_ok() && sol.delta_cmd() < 0.0);
//! ```

mod actuator;
mod mpc;
mod pid;
mod vehicle;

pub use actuator::Actuator;
pub use mpc::{
    LateralMpc, MpcInput, MpcMode, MpcSolution, MpcState, MpcStatus, MpcWeights, N as MPC_N, interval_s, node_times,
    state_after_delay,
};
pub use pid::LongitudinalPid;
pub use vehicle::{Plant, PlantModel, PlantState, VehicleParams};
