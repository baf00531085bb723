//! A lateral stack's decision for one 20 Hz frame: OpenPilot's planner and MPC (OpenPilot
//! v0.6.6 `pathplanner.py`: lane planner → delay compensation → lateral MPC → steering-wheel
//! angle), or the mitigated planner (state cache or hold, uncertainty bounds, Algorithm 2,
//! Algorithm 1's speed reference) followed by the same MPC.

use crate::clock::FRAME_S;
use crate::pipeline::StackKind;
use alc_control::{LateralMpc, MpcInput, MpcMode, MpcStatus, MpcWeights, VehicleParams, state_after_delay};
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

    /// OpenPilot's decision (no mitigation) on a plan and its control.
    fn unmitigated(plan: Option<PathPlan>, control: Control) -> Decision {
        Decision {
            confidence: plan.map_or(f64::NAN, |p| p.lr_prob),
            plan,
            steer_cmd_rad: control.steer_cmd_rad,
            mpc_status: control.mpc_status,
            low_confidence: false,
            source: FrameSource::Current,
            speed_ref_mps: None,
            fault: control.fault,
        }
    }
}

/// What the MPC side commanded.
#[derive(Debug, Clone, PartialEq)]
struct Control {
    mpc_status: MpcStatus,
    steer_cmd_rad: f64,
    fault: Option<String>,
}

/// OpenPilot's lateral control: its lane planner and MPC with their state (lane width, warm
/// start, the last command for the delay compensation).
#[derive(Debug, Clone)]
pub struct Lateral {
    planner: OpenPilotPlanner,
    mpc: LateralMpc,
    vehicle: VehicleParams,
    delta_prev: f64,
}

impl Lateral {
    fn new(vehicle: VehicleParams, mpc_mode: MpcMode) -> Lateral {
        let weights = MpcWeights { steer_rate: vehicle.steer_rate_cost, ..MpcWeights::default() };
        Lateral {
            planner: OpenPilotPlanner::default(),
            mpc: LateralMpc::new(weights, mpc_mode),
            vehicle,
            delta_prev: 0.0,
        }
    }

    /// Runs the MPC on a plan; `steer_angle_rad` is the measured steering-wheel angle.
    fn control(&mut self, plan: &PathPlan, speed_mps: f64, steer_angle_rad: f64) -> Control {
        let v = &self.vehicle;
        let cf = v.curvature_factor(speed_mps);
        let x0 = state_after_delay(speed_mps, steer_angle_rad, cf, v.steer_ratio, v.actuator_delay_s, self.delta_prev);
        let input = MpcInput {
            d_poly: plan.d_poly,
            l_poly: plan.l_poly,
            r_poly: plan.r_poly,
            l_prob: plan.l_prob,
            r_prob: plan.r_prob,
            lane_width_m: plan.lane_width_m,
            speed_mps,
            curvature_factor: cf,
            x0,
        };
        let sol = self.mpc.solve(&input);
        if !sol.status.is_ok() {
            let status = sol.status;
            return self.hold(steer_angle_rad, status, format!("MPC {status:?}: holding the current angle"));
        }
        let delta = sol.delta_cmd();
        self.delta_prev = delta;
        Control { mpc_status: sol.status, steer_cmd_rad: delta * self.vehicle.steer_ratio, fault: None }
    }

    /// Holds the current angle (a frame that cannot be planned, a failed solve); the next
    /// solve's delay compensation starts from it.
    fn hold(&mut self, steer_angle_rad: f64, status: MpcStatus, fault: String) -> Control {
        self.delta_prev = steer_angle_rad / self.vehicle.steer_ratio;
        Control { mpc_status: status, steer_cmd_rad: steer_angle_rad, fault: Some(fault) }
    }
}

/// A stack with its state (lane-width estimate, cache or hold, MPC warm start).
#[derive(Debug, Clone)]
pub enum Stack {
    OpenPilot(Lateral),
    Mitigated { control: Lateral, planner: Box<MitigatedPlanner> },
}

impl Stack {
    pub fn new(kind: &StackKind, vehicle: VehicleParams, mpc_mode: MpcMode) -> Stack {
        let lateral = Lateral::new(vehicle, mpc_mode);
        match kind {
            StackKind::OpenPilot => Stack::OpenPilot(lateral),
            StackKind::Mitigated { config } => {
                Stack::Mitigated { control: lateral, planner: Box::new(MitigatedPlanner::new(*config)) }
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
        let unfit = |e: &dyn std::fmt::Display| format!("perception frame does not fit: {e}");
        match self {
            Stack::OpenPilot(lateral) => match lateral.planner.plan(frame, speed_mps) {
                Ok(plan) => {
                    let control = lateral.control(&plan, speed_mps, steer_angle_rad);
                    Decision::unmitigated(Some(plan), control)
                }
                Err(e) => Decision::unmitigated(None, lateral.hold(steer_angle_rad, MpcStatus::NonFinite, unfit(&e))),
            },
            Stack::Mitigated { control, planner } => {
                match planner.plan(frame, &PlanContext { pose, t, speed_mps, cruise_mps, dt_s: FRAME_S }) {
                    Ok(mp) => {
                        let out = control.control(&mp.plan, speed_mps, steer_angle_rad);
                        Decision {
                            plan: Some(mp.plan),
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
                        let out = control.hold(steer_angle_rad, MpcStatus::NonFinite, unfit(&e));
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
        let lateral = match self {
            Stack::OpenPilot(l) | Stack::Mitigated { control: l, .. } => l,
        };
        let out = lateral.hold(steer_angle_rad, MpcStatus::NonFinite, why.to_owned());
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
