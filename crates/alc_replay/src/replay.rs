//! Closed-loop counterfactual replay of one pipeline over a logged drive.
//!
//! The replayed car starts from the logged state of the first frame (pose, speed, yaw rate,
//! steering angle) and is driven by the pipeline on the vehicle model, exactly as in the
//! simulator: plant at 100 Hz, planner and MPC at 20 Hz, the actuator's delay and rate limit.
//! Each step re-perceives a logged frame from the replayed pose (geometric mode: the logged
//! lane points are moved logged ego → world → replayed ego and resampled on the grid). Which
//! logged frame a step uses is a choice: the one at the same time, or the one taken at the
//! same travelled distance (default: what a camera at the replayed car's place along the road
//! would have seen — it matters when speed adaptation slows the car down).

use crate::frames::LoggedFrame;
use alc_control::{Actuator, LateralMpc, LongitudinalPid, MpcMode, MpcStatus, MpcWeights, OpenPilotAlc, Plant, PlantModel, PlantState, VehicleParams};
use alc_core::{reproject, Pose2, TimeNs};
use alc_plan::{FrameSource, MitigatedPlanner, MitigationConfig, OpenPilotPlanner};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Which logged frame a replay step re-perceives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FrameMapping {
    SameTime,
    #[default]
    SameDistance,
}

/// What a pipeline is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", tag = "stack")]
pub enum PipelineKind {
    /// The original OpenPilot planner and MPC.
    OpenPilot,
    /// The uncertainty-aware planner and MPC (with speed adaptation when configured).
    Mitigated { config: MitigationConfig },
}

/// A named pipeline to replay.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct PipelineSpec {
    pub name: String,
    pub kind: PipelineKind,
}

/// Replay settings shared by every pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ReplayConfig {
    pub plant: PlantModel,
    pub mpc_mode: MpcMode,
    pub mapping: FrameMapping,
    /// How far back (s) logged frames stay available for the same-distance mapping.
    pub history_s: f64,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        ReplayConfig { plant: PlantModel::DynamicBicycle, mpc_mode: MpcMode::Rti, mapping: FrameMapping::SameDistance, history_s: 30.0 }
    }
}

/// One replayed 20 Hz step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayStep {
    pub t: TimeNs,
    /// Replayed pose (world frame of the log).
    pub pose: Pose2,
    pub speed_mps: f64,
    pub steer_cmd_rad: f64,
    pub steer_angle_rad: f64,
    pub mpc_status: MpcStatus,
    /// Index of the logged frame re-perceived.
    pub used_frame: usize,
    pub confidence: f64,
    pub low_confidence: bool,
    pub source: FrameSource,
    /// The desired path's lateral offset at 10, 30 and 50 m, m (+left).
    pub desired_y_m: [f64; 3],
    /// Replayed distance travelled, m.
    pub s_m: f64,
}

/// The logged frames a replay may still use.
#[derive(Debug, Default)]
pub struct FrameHistory {
    frames: VecDeque<LoggedFrame>,
}

impl FrameHistory {
    pub fn push(&mut self, f: LoggedFrame, keep_s: f64) {
        let keep = TimeNs::from_secs_f64(keep_s);
        self.frames.push_back(f);
        while self.frames.len() > 2 && self.frames.back().zip(self.frames.front()).is_some_and(|(b, a)| b.stamp.saturating_sub(a.stamp) > keep) {
            self.frames.pop_front();
        }
    }

    pub fn latest(&self) -> Option<&LoggedFrame> {
        self.frames.back()
    }

    /// The frame at index `i`, if still held.
    pub fn get(&self, i: usize) -> Option<&LoggedFrame> {
        let first = self.frames.front()?.index;
        self.frames.get(i.checked_sub(first)?)
    }

    /// The latest frame taken at or before distance `s` (not later than `upto`).
    fn at_distance(&self, s: f64, upto: usize) -> Option<&LoggedFrame> {
        let mut best = None;
        for f in self.frames.iter().filter(|f| f.index <= upto && f.pose.is_some()) {
            if f.s_m <= s + 1e-6 || best.is_none() {
                best = Some(f);
            } else {
                break;
            }
        }
        best
    }
}

/// Re-perceives a logged frame from the replayed pose (the image-level counterfactual): the
/// caller warps the frame's camera image to the new viewpoint and runs its perception on it.
pub trait Reperceive {
    /// `src` is the logged frame (with `src.image`), `from` its pose, `to` the replayed pose;
    /// `key` identifies the step (for seeded sampling). `None` falls back to the geometric
    /// re-perception of the logged lane points.
    fn reperceive(&mut self, src: &LoggedFrame, from: &Pose2, to: &Pose2, key: u64) -> Option<alc_core::LanePerception>;
}

enum Stack {
    OpenPilot(OpenPilotAlc),
    Mitigated { control: OpenPilotAlc, planner: Box<MitigatedPlanner> },
}

/// One pipeline's replayed car.
pub struct Replay {
    pub spec: PipelineSpec,
    cfg: ReplayConfig,
    vehicle: VehicleParams,
    stack: Stack,
    plant: Option<Plant>,
    actuator: Actuator,
    speed: f64,
    v_ref: f64,
    pid: LongitudinalPid,
    s_m: f64,
    pub steps: Vec<ReplayStep>,
    pub mpc_failures: u64,
    /// Steps re-perceived from a warped camera image.
    pub image_steps: u64,
}

impl std::fmt::Debug for Replay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Replay").field("spec", &self.spec).field("steps", &self.steps.len()).finish_non_exhaustive()
    }
}

const FRAME_S: f64 = 0.05;
const TICKS: usize = 5;

impl Replay {
    pub fn new(spec: PipelineSpec, cfg: ReplayConfig, vehicle: VehicleParams) -> Self {
        let mpc = || LateralMpc::new(MpcWeights { steer_rate: vehicle.steer_rate_cost, ..MpcWeights::default() }, cfg.mpc_mode);
        let alc = || OpenPilotAlc::new(vehicle, OpenPilotPlanner::default(), mpc());
        let stack = match spec.kind {
            PipelineKind::OpenPilot => Stack::OpenPilot(alc()),
            PipelineKind::Mitigated { config } => Stack::Mitigated { control: alc(), planner: Box::new(MitigatedPlanner::new(config)) },
        };
        Replay { spec, cfg, vehicle, stack, plant: None, actuator: Actuator::new(vehicle.actuator_delay_s, vehicle.steer_rate_limit_rps, 0.0), speed: 0.0, v_ref: 0.0, pid: LongitudinalPid::default(), s_m: 0.0, steps: Vec::new(), mpc_failures: 0, image_steps: 0 }
    }

    fn start(&mut self, f: &LoggedFrame) -> bool {
        let (Some(pose), Some(v)) = (f.pose, f.vehicle.as_ref()) else { return false };
        let p = &self.vehicle;
        let u = v.speed_mps.max(0.1);
        // Lateral speed of a steady turn at the logged yaw rate (0 on a straight).
        let (cf, cr, af, ar, m) = (p.c_front(), p.c_rear(), p.center_to_front_m, p.center_to_rear_m(), p.mass_kg);
        let sa = v.steering_wheel_angle_rad;
        let v_lat = if self.cfg.plant == PlantModel::DynamicBicycle && u > 1.0 {
            -((-(cf * af - cr * ar) / (m * u) - u) * v.yaw_rate_rps + cf / m / p.steer_ratio * sa) / (-(cf + cr) / (m * u))
        } else {
            0.0
        };
        self.plant = Some(Plant::new(*p, self.cfg.plant, PlantState { x_m: pose.x_m, y_m: pose.y_m, yaw_rad: pose.yaw_rad, v_lat_mps: v_lat, yaw_rate_rps: v.yaw_rate_rps }));
        self.actuator = Actuator::new(p.actuator_delay_s, p.steer_rate_limit_rps, sa);
        self.speed = v.speed_mps;
        self.v_ref = v.speed_mps;
        true
    }

    /// Replays the step of logged frame `f` (the newest in `history`); `next_speed` is the
    /// logged speed at the next frame (for the speed profile within the step). With
    /// `reperceive`, frames that carry an image are re-perceived from their warped image.
    pub fn step(&mut self, history: &FrameHistory, f: &LoggedFrame, next_speed: Option<f64>, reperceive: Option<&mut dyn Reperceive>) {
        if self.plant.is_none() && !self.start(f) {
            return;
        }
        let Some(plant) = self.plant.as_ref() else { return };
        let st = plant.state;
        let pose = Pose2::new(st.x_m, st.y_m, st.yaw_rad);
        let src = match self.cfg.mapping {
            FrameMapping::SameTime => Some(f),
            FrameMapping::SameDistance => history.at_distance(self.s_m, f.index),
        };
        let Some(src) = src.filter(|s| s.pose.is_some()) else { return };
        let Some(src_pose) = src.pose else { return };
        let warped = match (reperceive, &src.image) {
            (Some(r), Some(_)) => r.reperceive(src, &src_pose, &pose, f.index as u64),
            _ => None,
        };
        self.image_steps += u64::from(warped.is_some());
        let mut frame = warped.unwrap_or_else(|| reproject(&src.perception, &src_pose, &pose));
        frame.header.stamp = f.stamp;
        let cruise = f.vehicle.as_ref().map_or(self.speed, |v| v.speed_mps);
        let cruise_next = next_speed.unwrap_or(cruise);
        let angle = self.actuator.angle_rad;
        let (cmd, status, conf, low, source, desired, ramp) = match &mut self.stack {
            Stack::OpenPilot(alc) => {
                let out = alc.step(&frame, self.speed, angle);
                let conf = out.plan.map_or(f64::NAN, |p| p.lr_prob);
                let d = out.plan.map_or([f64::NAN; 3], |p| [10.0, 30.0, 50.0].map(|x| p.d_poly.eval(x)));
                (out.steer_cmd_rad, out.mpc_status, conf, false, FrameSource::Current, d, false)
            }
            Stack::Mitigated { control, planner } => match planner.plan(&frame, pose, f.stamp, self.speed, FRAME_S) {
                Ok(mp) => {
                    let out = control.control(mp.plan, self.speed, angle);
                    let d = [10.0, 30.0, 50.0].map(|x| mp.plan.d_poly.eval(x));
                    (out.steer_cmd_rad, out.mpc_status, mp.confidence, mp.low_confidence, mp.source, d, mp.speed_ref_mps.is_some())
                }
                Err(_) => (angle, MpcStatus::NonFinite, f64::NAN, true, FrameSource::Current, [f64::NAN; 3], false),
            },
        };
        if !status.is_ok() {
            self.mpc_failures += 1;
        }
        self.actuator.command(f.stamp, cmd);
        // Speed: the logged profile, or Algorithm 1's ramp towards v_min while confidence is low.
        let adapt = match &self.stack {
            Stack::Mitigated { planner, .. } => planner.config.speed_adaptation,
            Stack::OpenPilot(_) => None,
        };
        let (v_ref_end, slope) = match (ramp, adapt) {
            (true, Some(a)) => {
                let v = (self.v_ref - a.alpha_max_mps2 * FRAME_S).max(a.v_min_mps.min(self.v_ref));
                (v, (v - self.v_ref) / FRAME_S)
            }
            _ => (cruise_next, (cruise_next - cruise) / FRAME_S),
        };
        let uses_pid = adapt.is_some();
        let v_ref_start = if ramp { self.v_ref } else { cruise };
        let Some(plant) = self.plant.as_mut() else { return };
        let speed0 = self.speed;
        let dt = FRAME_S / TICKS as f64;
        for i in 0..TICKS {
            let tick = TimeNs(f.stamp.0 + TimeNs::from_secs_f64((i + 1) as f64 * dt).0);
            let a = self.actuator.step(tick, dt);
            let u = self.speed;
            plant.step(a, u, dt);
            self.s_m += u * dt;
            let frac = (i + 1) as f64 / TICKS as f64;
            let target = v_ref_start + frac * (v_ref_end - v_ref_start);
            self.speed = if uses_pid {
                (self.speed + self.pid.accel(target, slope, self.speed, dt) * dt).max(0.0)
            } else {
                target
            };
        }
        self.v_ref = v_ref_end;
        self.steps.push(ReplayStep {
            t: f.stamp,
            pose,
            speed_mps: speed0,
            steer_cmd_rad: cmd,
            steer_angle_rad: angle,
            mpc_status: status,
            used_frame: src.index,
            confidence: conf,
            low_confidence: low,
            source,
            desired_y_m: desired,
            s_m: self.s_m,
        });
    }
}
