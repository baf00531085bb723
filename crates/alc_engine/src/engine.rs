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
//! 4. five plant ticks of 10 ms: each holds the actuator's angle at the tick's start (so a
//!    command issued at `t` first moves the plant in the tick that starts at `t + 0.12 s`, the
//!    delay the MPC compensates), and the plant is integrated over it.

use crate::clock::{FRAME_S, PLANT_S, TICKS_PER_FRAME, tick_start};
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
    /// The steering-wheel angle the plant was driven with in each of the frame's ticks, rad.
    pub tick_steer_rad: [f64; TICKS_PER_FRAME],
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
    /// The driver's own angle at the wheel, rad (+left): what an override adds to the
    /// actuator's (simulated drives; 0 in replays).
    driver_steer_rad: f64,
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
            driver_steer_rad: 0.0,
        }
    }

    /// The driver's angle at the wheel from the next frame on, rad (+left; 0: hands off).
    pub fn set_driver_steer(&mut self, rad: f64) {
        self.driver_steer_rad = rad;
    }

    pub fn vehicle(&self) -> &VehicleParams {
        &self.vehicle
    }

    /// This engine with its mitigated stack's planner replaced by `planner` (everything else —
    /// plant, actuator, speed, the MPC's warm start — as it is): how a replay that followed this
    /// one forks from it. `None` when the stack is not a mitigated one.
    pub fn with_planner(&self, planner: alc_plan::MitigatedPlanner) -> Option<Engine> {
        let mut e = self.clone();
        match &mut e.stack {
            Stack::Mitigated { planner: p, .. } => **p = planner,
            Stack::OpenPilot(_) => return None,
        }
        Some(e)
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
        // The angle over the tick that starts now: commands due by `t` take effect here. It is
        // what the stack measures.
        let angle = self.actuator.step(t, PLANT_S) + self.driver_steer_rad;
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
        let mut tick_steer_rad = [angle; TICKS_PER_FRAME];
        for (i, sa) in tick_steer_rad.iter_mut().enumerate() {
            // Each tick holds the angle the actuator has at the tick's start, so a command
            // issued at `t` first moves the plant in the tick that starts at `t` + delay.
            if i > 0 {
                *sa = self.actuator.step(tick_start(t, i), PLANT_S) + self.driver_steer_rad;
            }
            let sa = *sa;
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
        EngineStep {
            t,
            state,
            speed_mps: speed,
            steer_angle_rad: angle,
            decision,
            driven_m: self.driven_m,
            tick_steer_rad,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::{FRAME_NS, PLANT_NS};
    use alc_core::LaneLine;

    /// Lanes as seen from a car `offset_m` left of the centre of a straight road.
    fn frame(offset_m: f32) -> LanePerception {
        let line =
            |y: f32| LaneLine { y_m: vec![y - offset_m; 60], std_m: vec![0.1; 60], prob: 0.95, model_std_m: vec![] };
        LanePerception {
            x_m: (0..60).map(|i| i as f32 * 2.0).collect(),
            left: line(1.8),
            right: line(-1.8),
            path: line(0.0),
            ..Default::default()
        }
    }

    fn engine(kind: &StackKind, offset_m: f64) -> Engine {
        let start = Start {
            state: PlantState { y_m: offset_m, ..PlantState::default() },
            steer_angle_rad: 0.0,
            speed_mps: 25.0,
        };
        Engine::new(kind, VehicleParams::rav4(), LoopConfig::default(), start)
    }

    #[test]
    fn a_command_first_moves_the_plant_one_actuator_delay_after_it_is_issued() {
        let car = VehicleParams::rav4();
        let delay_ticks = (car.actuator_delay_s / PLANT_S).round() as usize;
        assert_eq!(delay_ticks, 12);
        // Frame 0 sees the car 0.5 m left of the centre and commands a right turn; the frames
        // after it see nothing, so the stack holds (commands the angle it measures: 0 until the
        // first command arrives).
        let mut e = engine(&StackKind::OpenPilot, 0.5);
        let first = e.step(TimeNs(0), Some(&frame(0.5)), &|_| 25.0);
        assert!(first.decision.steer_cmd_rad < -1e-4, "{}", first.decision.steer_cmd_rad);
        let mut angles = first.tick_steer_rad.to_vec();
        let mut yaw_rates = vec![first.state.yaw_rate_rps];
        for k in 1..6 {
            let s = e.step(TimeNs(k * FRAME_NS), None, &|_| 25.0);
            angles.extend(s.tick_steer_rad);
            yaw_rates.push(s.state.yaw_rate_rps);
        }
        let moving = angles.iter().position(|a| *a != 0.0).expect("the command arrives");
        assert_eq!(moving, delay_ticks, "first moving tick (ticks from the command): {angles:?}");
        // One rate-limited step in that tick.
        assert!((angles[moving] + car.steer_rate_limit_rps * PLANT_S).abs() < 1e-12, "{}", angles[moving]);
        // The plant has not turned before it (frames at 0, 50 and 100 ms: yaw rate 0); by 150 ms it has.
        assert_eq!(&yaw_rates[..3], &[0.0, 0.0, 0.0]);
        assert!(yaw_rates[3] < 0.0);
        assert_eq!(PLANT_NS * delay_ticks as i64, TimeNs::from_secs_f64(car.actuator_delay_s).0);
    }

    #[test]
    fn the_speed_follows_the_cruise_or_algorithm_1() {
        // OpenPilot follows the cruise profile exactly.
        let mut e = engine(&StackKind::OpenPilot, 0.0);
        let s = e.step(TimeNs(0), Some(&frame(0.0)), &|i| 25.0 - 0.1 * i as f64);
        assert_eq!(s.speed_mps, 25.0);
        assert!((e.speed_mps() - 24.5).abs() < 1e-12);
        assert!((e.driven_m() - (25.0 + 24.9 + 24.8 + 24.7 + 24.6) * PLANT_S).abs() < 1e-12);
        // The paper's stack on a low-confidence frame slows down at α_max (PID-tracked).
        let paper = alc_plan::MitigationConfig::paper();
        let alpha = paper.speed_adaptation.expect("on").alpha_max_mps2;
        let mut e = engine(&StackKind::Mitigated { config: paper }, 0.0);
        let mut low = frame(0.0);
        low.left.prob = 0.2;
        low.right.prob = 0.2;
        let mut last = None;
        for k in 0..40 {
            last = Some(e.step(TimeNs(k * FRAME_NS), Some(&low), &|_| 25.0));
        }
        let last = last.expect("stepped");
        assert!(last.decision.low_confidence);
        let v_ref = last.decision.speed_ref_mps.expect("Algorithm 1 applies");
        assert!((v_ref - (25.0 - alpha * 40.0 * FRAME_S)).abs() < 1e-9, "{v_ref}");
        assert!((e.speed_mps() - v_ref).abs() < 0.05, "tracked: {} vs {v_ref}", e.speed_mps());
        // Confidence back: the reference is gone and the car returns towards the cruise.
        let back = e.step(TimeNs(40 * FRAME_NS), Some(&frame(0.0)), &|_| 25.0);
        assert_eq!(back.decision.speed_ref_mps, None);
        assert!(e.speed_mps() > back.speed_mps);
    }
}
