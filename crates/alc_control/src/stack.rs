//! The original OpenPilot lateral stack of one 20 Hz step: lane planner → delay compensation →
//! lateral MPC → steering-wheel angle command (OpenPilot v0.6.6 `pathplanner.py`).

use crate::mpc::{LateralMpc, MpcInput, MpcSolution, MpcStatus, state_after_delay};
use crate::vehicle::VehicleParams;
use alc_core::LanePerception;
use alc_plan::{OpenPilotPlanner, PathPlan};
use serde::{Deserialize, Serialize};

/// What one step decided.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlcStep {
    /// `None` when the frame could not be fitted.
    pub plan: Option<PathPlan>,
    pub mpc_status: MpcStatus,
    pub mpc: Option<MpcSolution>,
    /// Commanded steering-wheel angle, rad (+left).
    pub steer_cmd_rad: f64,
    /// Why the step held the current angle, if it did.
    pub fault: Option<String>,
}

/// OpenPilot's planner and MPC with their state (lane width, warm start, last command).
#[derive(Debug, Clone)]
pub struct OpenPilotAlc {
    pub planner: OpenPilotPlanner,
    pub mpc: LateralMpc,
    pub vehicle: VehicleParams,
    delta_prev: f64,
}

impl OpenPilotAlc {
    pub fn new(vehicle: VehicleParams, planner: OpenPilotPlanner, mpc: LateralMpc) -> Self {
        OpenPilotAlc { planner, mpc, vehicle, delta_prev: 0.0 }
    }

    /// Plans and controls one frame. `steer_angle_rad` is the measured steering-wheel angle.
    pub fn step(&mut self, frame: &LanePerception, speed_mps: f64, steer_angle_rad: f64) -> AlcStep {
        let plan = match self.planner.plan(frame, speed_mps) {
            Ok(p) => p,
            Err(e) => {
                return self.hold(
                    steer_angle_rad,
                    None,
                    MpcStatus::NonFinite,
                    None,
                    format!("perception frame does not fit: {e}"),
                );
            }
        };
        self.control(plan, speed_mps, steer_angle_rad)
    }

    /// Runs the MPC on a plan (shared with planners that compute the plan differently).
    pub fn control(&mut self, plan: PathPlan, speed_mps: f64, steer_angle_rad: f64) -> AlcStep {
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
            return self.hold(
                steer_angle_rad,
                Some(plan),
                status,
                Some(sol),
                format!("MPC {status:?}: holding the current angle"),
            );
        }
        let delta = sol.delta_cmd();
        self.delta_prev = delta;
        AlcStep {
            plan: Some(plan),
            mpc_status: sol.status,
            mpc: Some(sol),
            steer_cmd_rad: delta * self.vehicle.steer_ratio,
            fault: None,
        }
    }

    /// Holds the current angle (a frame that cannot be planned, a failed solve); the next
    /// solve's delay compensation starts from it.
    pub fn hold(
        &mut self,
        steer_angle_rad: f64,
        plan: Option<PathPlan>,
        status: MpcStatus,
        mpc: Option<MpcSolution>,
        fault: String,
    ) -> AlcStep {
        self.delta_prev = steer_angle_rad / self.vehicle.steer_ratio;
        AlcStep { plan, mpc_status: status, mpc, steer_cmd_rad: steer_angle_rad, fault: Some(fault) }
    }
}
