//! The one closed loop: a stack at 20 Hz on the vehicle model at 100 Hz.
//!
//! Per frame at time `t`: the driver perceives from [`Engine::pose`] (where frames come from is
//! the driver's business: the synthetic effect model, the network on rendered frames, a logged
//! frame re-perceived from the replayed pose), then [`Engine::step`]:
//!
//! 1. the stack decides on the frame with the car's speed and the measured steering-wheel angle;
//! 2. the command enters the actuator (delay, rate limit);
//! 3. the longitudinal side sets the frame's speed: the cruise profile the driver gives (the
//!    scenario's or the logged speed), or, for a stack with speed adaptation, Algorithm 1's
//!    reference ramp tracked by the longitudinal PID;
//! 4. five plant ticks of 10 ms: the actuator's angle of the tick, the plant integrated over it.

use crate::clock::{tick_start, FRAME_S, PLANT_S, TICKS_PER_FRAME};
use crate::pipeline::StackKind;
use crate::stack::{Decision, Stack};
use alc_control::{Actuator, LongitudinalPid, MpcMode, Plant, PlantModel, PlantState, VehicleParams};
use alc_core::{LanePerception, Pose2, TimeNs};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// The vehicle and solver an engine runs with.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LoopConfig {
    pub plant: PlantModel,
    pub mpc_mode: MpcMode,
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig { plant: PlantModel::DynamicBicycle, mpc_mode: MpcMode::Rti }
    }
}

/// Where a drive starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Start {
    pub state: PlantState,
    /// The steering-wheel angle, rad (the actuator holds it until the first command arrives).
    pub steer_angle_rad: f64,
    pub speed_mps: f64,
}

/// One frame of the closed loop, as the stack saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct EngineStep {
    pub t: TimeNs,
    /// The plant's state at `t` (before the frame's ticks).
    pub state: PlantState,
    /// The speed at `t`, m/s.
    pub speed_mps: f64,
    /// The steering-wheel angle measured at `t`, rad.
    pub steer_angle_rad: f64,
    pub decision: Decision,
    /// Distance driven by the end of the frame (speed × time), m.
    pub driven_m: f64,
}

impl EngineStep {
    pub fn pose(&self) -> Pose2 {
        Pose2::new(self.state.x_m, self.state.y_m, self.state.yaw_rad)
    }
}

/// The closed loop of one stack on one car.
#[derive(Debug, Clone)]
pub struct Engine {
    vehicle: VehicleParams,
    stack: Stack,
    plant: Plant,
    actuator: Actuator,
    speed_mps: f64,
    pid: LongitudinalPid,
    driven_m: f64,
}

impl Engine {
    pub fn new(kind: &StackKind, vehicle: VehicleParams, cfg: LoopConfig, start: Start) -> Engine {
        Engine {
            vehicle,
            stack: Stack::new(kind, vehicle, cfg.mpc_mode),
            plant: Plant::new(vehicle, cfg.plant, start.state),
            actuator: Actuator::new(vehicle.actuator_delay_s, vehicle.steer_rate_limit_rps, start.steer_angle_rad),
            speed_mps: start.speed_mps,
            pid: LongitudinalPid::default(),
            driven_m: 0.0,
        }
    }

    pub fn vehicle(&self) -> &VehicleParams {
        &self.vehicle
    }

    /// The plant's state now.
    pub fn state(&self) -> &PlantState {
        &self.plant.state
    }

    /// The car's world pose now.
    pub fn pose(&self) -> Pose2 {
        let s = &self.plant.state;
        Pose2::new(s.x_m, s.y_m, s.yaw_rad)
    }

    /// The actual steering-wheel angle now, rad.
    pub fn steer_angle_rad(&self) -> f64 {
        self.actuator.angle_rad
    }

    /// The car's speed now, m/s.
    pub fn speed_mps(&self) -> f64 {
        self.speed_mps
    }

    /// Distance driven so far (speed × time), m.
    pub fn driven_m(&self) -> f64 {
        self.driven_m
    }

    /// Whether the stack sets its own speed (speed adaptation); otherwise it follows the cruise.
    pub fn adapts_speed(&self) -> bool {
        self.stack.adapts_speed()
    }

    /// Runs the frame that starts at `t` on `frame` (`None`: no frame, the stack holds its
    /// angle). `cruise(i)` is the speed the car would drive at the start of tick `i`
    /// (`i = 0..=5`; 5 is the next frame's start) without speed adaptation.
    pub fn step(&mut self, t: TimeNs, frame: Option<&LanePerception>, cruise: &dyn Fn(usize) -> f64) -> EngineStep {
        let state = self.plant.state;
        let pose = self.pose();
        let angle = self.actuator.angle_rad;
        let pid = self.stack.adapts_speed();
        let speed = if pid { self.speed_mps } else { cruise(0) };
        let ref_before = self.stack.speed_reference();
        let decision = match frame {
            Some(f) => self.stack.decide(f, pose, t, speed, cruise(0), angle),
            None => self.stack.hold(angle, "no perception frame"),
        };
        self.actuator.command(t, decision.steer_cmd_rad);
        // The speed reference over the frame: Algorithm 1's ramp while it applies, else the cruise.
        let (ref_start, ref_end) = match decision.speed_ref_mps {
            Some(end) => (ref_before.unwrap_or(cruise(0)), end),
            None => (cruise(0), cruise(TICKS_PER_FRAME)),
        };
        let slope = (ref_end - ref_start) / FRAME_S;
        self.speed_mps = speed;
        for i in 0..TICKS_PER_FRAME {
            let sa = self.actuator.step(tick_start(t, i + 1), PLANT_S);
            let u = if pid { self.speed_mps } else { cruise(i) };
            self.plant.step(sa, u, PLANT_S);
            self.driven_m += u * PLANT_S;
            self.speed_mps = if pid {
                let target = ref_start + (i + 1) as f64 / TICKS_PER_FRAME as f64 * (ref_end - ref_start);
                (self.speed_mps + self.pid.accel(target, slope, self.speed_mps, PLANT_S) * PLANT_S).max(0.0)
            } else {
                cruise(i + 1)
            };
        }
        EngineStep { t, state, speed_mps: speed, steer_angle_rad: angle, decision, driven_m: self.driven_m }
    }
}
