//! Lane planners: OpenPilot v0.6.6's lane planner (the baseline the paper attacks) and the
//! paper's uncertainty-aware planner with its variants.
//!
//! Frames and units: every polynomial is in the ego frame of its perception frame (x forward,
//! y left, m), cubic, highest power first ([`alc_core::Cubic`]).
//!
//! ```
//! use alc_core::{LaneLine, LanePerception};
//! use alc_plan::OpenPilotPlanner;
//!
//! let line = |y: f32| LaneLine { y_m: vec![y; 50], std_m: vec![0.1; 50], prob: 0.9, model_std_m: vec![] };
//! let frame = LanePerception { x_m: (0..50).map(|i| i as f32).collect(), left: line(1.8), right: line(-1.8), path: line(0.0), ..Default::default() };
//! let mut planner = OpenPilotPlanner::default();
//! let plan = planner.plan(&frame, 29.0).expect("plans");
//! assert!(plan.d_poly.c0().abs() < 0.1);
//! ```

mod bounds;
mod error;
mod fit;
mod lane_planner;
mod lane_width;
mod mitigated;

pub use bounds::{
    BoundFit, BoundFitter, NEAR_RANGE_M, bound_points, fit_bound, mean_total_std, sigma_total_near, total_std,
};
pub use error::FitError;
pub use fit::{fit_pinned_cubic, fit_pinned_cubic_f64};
pub use lane_planner::{CAMERA_OFFSET_M, DPoly, OpenPilotPlanner, PathPlan, PlannerOptions, calc_d_poly};
pub use lane_width::LaneWidthEstimator;
pub use mitigated::{
    DesiredPathMode, FrameSource, FrameSourceMode, LOW_CONFIDENCE, MitigatedPlan, MitigatedPlanner, MitigationConfig,
    NEURAL_SIGMA_TRIGGER_M, PlanContext, SpeedAdaptation, SpeedReference,
};
