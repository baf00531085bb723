//! Closed-loop counterfactual replay: what the original OpenPilot stack and the mitigated
//! stack would have done on a logged drive, each on the vehicle model, starting from the
//! logged state, re-perceiving the logged lane outputs from the replayed pose.
//!
//! [`FrameAssembler`] turns stream events into [`LoggedFrame`]s (perception with aligned
//! pose, vehicle state, ground truth, plan, control); [`Replay`] drives one pipeline;
//! [`CentreLine`] is the reference the deviations are measured from.

mod centre;
mod frames;
mod replay;

pub use centre::{CentreHint, CentreLine, CentrePoint, CentreSource};
pub use frames::{FrameAssembler, LoggedFrame, TrackSample};
pub use replay::{
    Following, FrameHistory, FrameMapping, Replay, ReplayConfig, ReplayStep, Sight, followers, step_all, stop_all,
};
