//! A lateral stack's decision for one 20 Hz frame: OpenPilot's planner and MPC, or the
//! mitigated planner (state cache or hold, uncertainty bounds, Algorithm 2, Algorithm 1's
//! speed reference) followed by the same MPC.

use crate::clock::FRAME_S;
use crate::pipeline::StackKind;
use alc_control::{LateralMpc, MpcMode, MpcStatus, MpcWeights, OpenPilotAlc, VehicleParams};
use alc_core::{LanePerception, Pose2, TimeNs};
use alc_plan::{FrameSource, MitigatedPlanner, OpenPilotPlanner, PathPlan, PlanContext};

/// What a stack decided at one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The plan the MPC ran on (for the mitigated stack: bounded lanes and the mitigated
    /// desired path); `None` when the frame could not be planned.
    pub plan: Option<PathPlan>,
    /// Steering-wheel angle command, rad (+left).
    pub steer_cmd_rad: f64,
    pub mpc_status: MpcStatus,
    /// The frame's confidence as the planner computed it (NaN without a plan).
    pub confidence: f64,
    /// The mitigation engaged (always `false` for OpenPilot).
    pub low_confidence: bool,
    /// Where the planner's lanes came from.
    pub source: FrameSource,
    /// Algorithm 1's reference at the end of the frame, while it applies.
    pub speed_ref_mps: Option<f64>,
    /// Why the stack held the current angle, if it did.
    pub fault: Option<String>,
}

impl Decision {
    /// The desired path's lateral offset at 10, 30 and 50 m ahead, m (+left; NaN without a plan).
    pub fn desired_y_m(&self) -> [f64; 3] {
        self.plan.map_or([f64::NAN; 3], |p| [10.0, 30.0, 50.0].map(|x| p.d_poly.eval(x)))
    }
}

/// A stack with its state (lane-width estimate, cache or hold, MPC warm start).
#[derive(Debug, Clone)]
pub enum Stack {
    OpenPilot(OpenPilotAlc),
    Mitigated { control: OpenPilotAlc, planner: Box<MitigatedPlanner> },
}

impl Stack {
    pub fn new(kind: &StackKind, vehicle: VehicleParams, mpc_mode: MpcMode) -> Stack {
        let alc = OpenPilotAlc::new(
            vehicle,
            OpenPilotPlanner::default(),
            LateralMpc::new(MpcWeights { steer_rate: vehicle.steer_rate_cost, ..MpcWeights::default() }, mpc_mode),
        );
        match kind {
            StackKind::OpenPilot => Stack::OpenPilot(alc),
            StackKind::Mitigated { config } => {
                Stack::Mitigated { control: alc, planner: Box::new(MitigatedPlanner::new(*config)) }
            }
        }
    }

    /// Whether the stack sets its own speed (Algorithm 1 with the longitudinal PID).
    pub fn adapts_speed(&self) -> bool {
        matches!(self, Stack::Mitigated { planner, .. } if planner.config.speed_adaptation.is_some())
    }

    /// Algorithm 1's reference as it stands before this frame, if active.
    pub fn speed_reference(&self) -> Option<f64> {
        match self {
            Stack::Mitigated { planner, .. } => planner.speed_reference(),
            Stack::OpenPilot(_) => None,
        }
    }

    /// Decides one frame perceived at world pose `pose` at `t`, the car at `speed_mps` with the
    /// steering wheel at `steer_angle_rad`; `cruise_mps` is the speed it would follow without
    /// speed adaptation.
    pub fn decide(
        &mut self,
        frame: &LanePerception,
        pose: Pose2,
        t: TimeNs,
        speed_mps: f64,
        cruise_mps: f64,
        steer_angle_rad: f64,
    ) -> Decision {
        match self {
            Stack::OpenPilot(alc) => {
                let out = alc.step(frame, speed_mps, steer_angle_rad);
                let confidence = out.plan.map_or(f64::NAN, |p| p.lr_prob);
                Decision {
                    plan: out.plan,
                    steer_cmd_rad: out.steer_cmd_rad,
                    mpc_status: out.mpc_status,
                    confidence,
                    low_confidence: false,
                    source: FrameSource::Current,
                    speed_ref_mps: None,
                    fault: out.fault,
                }
            }
            Stack::Mitigated { control, planner } => {
                match planner.plan(frame, &PlanContext { pose, t, speed_mps, cruise_mps, dt_s: FRAME_S }) {
                    Ok(mp) => {
                        let out = control.control(mp.plan, speed_mps, steer_angle_rad);
                        Decision {
                            plan: out.plan,
                            steer_cmd_rad: out.steer_cmd_rad,
                            mpc_status: out.mpc_status,
                            confidence: mp.confidence,
                            low_confidence: mp.low_confidence,
                            source: mp.source,
                            speed_ref_mps: mp.speed_ref_mps,
                            fault: out.fault,
                        }
                    }
                    Err(e) => {
                        let out = control.hold(
                            steer_angle_rad,
                            None,
                            MpcStatus::NonFinite,
                            None,
                            format!("perception frame does not fit: {e}"),
                        );
                        Decision {
                            plan: None,
                            steer_cmd_rad: out.steer_cmd_rad,
                            mpc_status: out.mpc_status,
                            confidence: f64::NAN,
                            low_confidence: true,
                            source: FrameSource::Current,
                            speed_ref_mps: None,
                            fault: out.fault,
                        }
                    }
                }
            }
        }
    }

    /// Holds the current angle: no frame to plan on.
    pub fn hold(&mut self, steer_angle_rad: f64, why: &str) -> Decision {
        let alc = match self {
            Stack::OpenPilot(alc) | Stack::Mitigated { control: alc, .. } => alc,
        };
        let out = alc.hold(steer_angle_rad, None, MpcStatus::NonFinite, None, why.to_owned());
        Decision {
            plan: None,
            steer_cmd_rad: out.steer_cmd_rad,
            mpc_status: out.mpc_status,
            confidence: f64::NAN,
            low_confidence: false,
            source: FrameSource::Current,
            speed_ref_mps: None,
            fault: out.fault,
        }
    }
}
