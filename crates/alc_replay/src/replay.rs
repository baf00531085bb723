//! Closed-loop counterfactual replay of one pipeline over a logged drive.
//!
//! The replayed car starts from the logged state of the first frame (pose, speed, yaw rate,
//! steering angle) and is driven by the pipeline on the vehicle model, exactly as in the
//! simulator: plant at 100 Hz, planner and MPC at 20 Hz, the actuator's delay and rate limit.
//! Each step re-perceives a logged frame from the replayed pose (geometric mode: the logged
//! lane points are moved logged ego → world → replayed ego and resampled on the grid). Which
//! logged frame a step uses is a choice: the one at the same time, or the one taken at the
//! same place along the logged track (default, `same_distance`: what a camera at the replayed
//! car's place along the road would have seen — it matters when speed adaptation slows the car
//! down).

use crate::frames::LoggedFrame;
use alc_control::{MpcMode, MpcStatus, PlantModel, PlantState, VehicleParams};
use alc_core::{Pose2, TimeNs, reproject};
use alc_engine::{Decision, Engine, FRAME_S, LoopConfig, Pipeline, StackKind, Start, TICKS_PER_FRAME};
use alc_plan::FrameSource;
use alc_plan::{MitigatedPlanner, PlanContext};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Which logged frame a replay step re-perceives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FrameMapping {
    /// The logged frame of the step's own time.
    SameTime,
    /// The logged frame taken where the replayed car is along the logged track.
    #[default]
    SameDistance,
}

/// Replay settings shared by every pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayConfig {
    pub plant: PlantModel,
    pub mpc_mode: MpcMode,
    pub mapping: FrameMapping,
    /// How far back (s) logged frames stay available for the same-distance mapping.
    pub history_s: f64,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        ReplayConfig {
            plant: PlantModel::DynamicBicycle,
            mpc_mode: MpcMode::Rti,
            mapping: FrameMapping::SameDistance,
            history_s: 30.0,
        }
    }
}

impl ReplayConfig {
    /// The closed loop's settings.
    pub fn loop_config(&self) -> LoopConfig {
        LoopConfig { plant: self.plant, mpc_mode: self.mpc_mode }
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
        while self.frames.len() > 2
            && self.frames.back().zip(self.frames.front()).is_some_and(|(b, a)| b.stamp.saturating_sub(a.stamp) > keep)
        {
            self.frames.pop_front();
        }
    }

    pub fn latest(&self) -> Option<&LoggedFrame> {
        self.frames.back()
    }

    /// Frame `i` of the history, or `f` itself when it is that frame.
    pub fn frame<'a>(&'a self, i: usize, f: &'a LoggedFrame) -> Option<&'a LoggedFrame> {
        if f.index == i { Some(f) } else { self.get(i) }
    }

    /// The frame at index `i`, if still held.
    pub fn get(&self, i: usize) -> Option<&LoggedFrame> {
        let first = self.frames.front()?.index;
        self.frames.get(i.checked_sub(first)?)
    }

    /// The logged frame taken at the replayed car's place along the logged track: `pose` is
    /// projected onto the polyline through the held frames' poses (from frame `hint` − 10 on,
    /// up to frame `upto`), and the frame whose own arc length `s_m` is nearest that station is
    /// taken. Both sides measure along the same logged polyline, so a replay that drives the
    /// logged trajectory re-perceives exactly the frame of its own step; a slower car re-uses a
    /// frame while it is nearest (the nearest, not the last one passed: the latter lagged by half
    /// a frame spacing on average, and the replayed mitigation saw the attack that much early in
    /// its development — docs/counterfactual.md).
    fn at_place(&self, pose: &Pose2, hint: usize, upto: usize) -> Option<&LoggedFrame> {
        let posed = || {
            self.frames
                .iter()
                .filter(|f| f.index + 10 >= hint && f.index <= upto)
                .filter_map(|f| f.pose.map(|p| (f, p)))
        };
        let mut best: Option<(f64, f64)> = None;
        let mut prev: Option<(&LoggedFrame, Pose2)> = None;
        for (f, p) in posed() {
            let candidate = match prev {
                None => ((pose.x_m - p.x_m).powi(2) + (pose.y_m - p.y_m).powi(2), f.s_m),
                Some((a, ap)) => {
                    let (dx, dy) = (p.x_m - ap.x_m, p.y_m - ap.y_m);
                    let len2 = dx * dx + dy * dy;
                    let t = if len2 > 0.0 {
                        (((pose.x_m - ap.x_m) * dx + (pose.y_m - ap.y_m) * dy) / len2).clamp(0.0, 1.0)
                    } else {
                        0.0
                    };
                    let d2 = (pose.x_m - ap.x_m - t * dx).powi(2) + (pose.y_m - ap.y_m - t * dy).powi(2);
                    (d2, a.s_m + t * (f.s_m - a.s_m))
                }
            };
            if best.is_none_or(|b| candidate.0 <= b.0) {
                best = Some(candidate);
            }
            prev = Some((f, p));
        }
        let (_, station) = best?;
        // The frame taken nearest that station (ties: the earlier one).
        posed().map(|(f, _)| f).min_by(|a, b| (a.s_m - station).abs().total_cmp(&(b.s_m - station).abs()))
    }
}

/// What a replay's stack was given and decided at a step.
struct Seen {
    frame: alc_core::LanePerception,
    ctx: PlanContext,
    decision: Decision,
}

/// A replay that follows another (its leader) while the two would decide alike: it runs only
/// its own planner, on the leader's frame, and takes the leader's step; at the first step where
/// its planner decides otherwise it forks — takes a copy of the leader's engine from before
/// that step with its own planner — and drives on its own. The leader must run the same engine
/// ([`Replay::can_follow`]), so a forked replay is exactly the replay that never followed.
#[derive(Debug, Clone)]
pub struct Following {
    pub leader: usize,
    planner: MitigatedPlanner,
}

impl Replay {
    /// Whether this replay may follow `leader`: both the mitigated stack, both with speed
    /// adaptation or both without (the engine's longitudinal side differs), the same replay
    /// settings and car.
    pub fn can_follow(&self, leader: &Replay) -> bool {
        match (&self.stack, &leader.stack) {
            (StackKind::Mitigated { config: a }, StackKind::Mitigated { config: b }) => {
                a.speed_adaptation.is_some() == b.speed_adaptation.is_some()
                    && self.cfg == leader.cfg
                    && self.vehicle == leader.vehicle
            }
            _ => false,
        }
    }

    fn planner_config(&self) -> Option<alc_plan::MitigationConfig> {
        match &self.stack {
            StackKind::Mitigated { config } => Some(*config),
            StackKind::OpenPilot => None,
        }
    }
}

/// Who follows whom among `replays` (stepped in this order): each mitigated replay follows the
/// first earlier replay it can follow that follows no one. `None` everywhere when `share` is off.
pub fn followers(replays: &[Replay], share: bool) -> Vec<Option<Following>> {
    let mut out: Vec<Option<Following>> = Vec::with_capacity(replays.len());
    for (i, r) in replays.iter().enumerate() {
        let leader = (0..i).find(|&j| out[j].is_none() && r.can_follow(&replays[j]));
        out.push(match (share, leader, r.planner_config()) {
            (true, Some(leader), Some(config)) => Some(Following { leader, planner: MitigatedPlanner::new(config) }),
            _ => None,
        });
    }
    out
}

/// Steps every replay by logged frame `f` (geometric re-perception), followers with their
/// leaders (see [`Following`]); the result is that of stepping each on its own.
pub fn step_all(
    replays: &mut [Replay],
    follow: &mut [Option<Following>],
    history: &FrameHistory,
    f: &LoggedFrame,
    next_speed: Option<f64>,
) {
    // A follower that forks is stepped with its leader: not again in this call.
    let mut stepped_here = vec![false; replays.len()];
    for i in 0..replays.len() {
        if follow[i].is_some() || stepped_here[i] {
            continue;
        }
        if !follow.iter().any(|x| x.as_ref().is_some_and(|x| x.leader == i)) {
            replays[i].step(history, f, next_speed);
            continue;
        }
        let (pre, pre_last) = (replays[i].engine.clone(), replays[i].last_used);
        let (steps_before, failures_before) = (replays[i].steps.len(), replays[i].mpc_failures);
        let seen = replays[i].sight(history, f).and_then(|s| replays[i].advance_seen(history, f, next_speed, &s, None));
        let stepped = replays[i].steps.len() > steps_before;
        for k in (i + 1)..replays.len() {
            let Some(fol) = follow[k].as_mut().filter(|x| x.leader == i) else { continue };
            let alike = match &seen {
                Some(seen) => {
                    let saved = fol.planner.clone();
                    let same =
                        fol.planner.plan(&seen.frame, &seen.ctx).is_ok_and(|mp| decides_alike(&mp, &seen.decision));
                    if !same {
                        fol.planner = saved;
                    }
                    same
                }
                // The leader took no step (no frame at its place, or no start): nor would this one.
                None => !stepped,
            };
            if alike {
                let (lead, this) = (replays[i].steps.last().cloned(), replays[i].last_used);
                let failures = replays[i].mpc_failures - failures_before;
                let r = &mut replays[k];
                if stepped {
                    r.steps.extend(lead);
                }
                r.last_used = this;
                r.mpc_failures += failures;
                continue;
            }
            let planner = fol.planner.clone();
            follow[k] = None;
            stepped_here[k] = true;
            let r = &mut replays[k];
            r.engine = pre.as_ref().and_then(|e| e.with_planner(planner));
            r.last_used = pre_last;
            r.step(history, f, next_speed);
        }
    }
}

/// Stops every replay (see [`Replay::stop`]) and starts the following afresh: after the stop
/// every replay starts a new stack, so followers follow again with new planners.
pub fn stop_all(replays: &mut [Replay], follow: &mut Vec<Option<Following>>, share: bool) {
    for r in replays.iter_mut() {
        r.stop();
    }
    *follow = followers(replays, share);
}

/// Whether a follower's plan makes its stack decide exactly as the leader's decision shows
/// (bitwise; a NaN anywhere forks).
fn decides_alike(mp: &alc_plan::MitigatedPlan, d: &Decision) -> bool {
    d.plan == Some(mp.plan)
        && d.confidence.to_bits() == mp.confidence.to_bits()
        && d.low_confidence == mp.low_confidence
        && d.source == mp.source
        && d.speed_ref_mps.map(f64::to_bits) == mp.speed_ref_mps.map(f64::to_bits)
        && d.fault.is_none()
}

/// Where a replay stands at a step: the logged frame it re-perceives (`src`, an index into the
/// history), that frame's pose and the replayed pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sight {
    pub src: usize,
    pub src_pose: Pose2,
    pub pose: Pose2,
}

/// One pipeline's replayed car: a driver of the closed-loop engine whose frames are logged
/// frames re-perceived from the replayed pose.
#[derive(Clone)]
pub struct Replay {
    pub pipeline: Pipeline,
    pub stack: StackKind,
    cfg: ReplayConfig,
    vehicle: VehicleParams,
    engine: Option<Engine>,
    /// The logged frame the previous step re-perceived (where the next search starts).
    last_used: usize,
    pub steps: Vec<ReplayStep>,
    pub mpc_failures: u64,
    /// Steps re-perceived from a warped camera image.
    pub image_steps: u64,
}

impl std::fmt::Debug for Replay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Replay")
            .field("pipeline", &self.pipeline)
            .field("steps", &self.steps.len())
            .finish_non_exhaustive()
    }
}

impl Replay {
    pub fn new(pipeline: Pipeline, stack: StackKind, cfg: ReplayConfig, vehicle: VehicleParams) -> Self {
        Replay {
            pipeline,
            stack,
            cfg,
            vehicle,
            engine: None,
            last_used: 0,
            steps: Vec::new(),
            mpc_failures: 0,
            image_steps: 0,
        }
    }

    /// Ends the replayed drive here: the next step starts the car afresh from that frame's
    /// logged state (a new stack: planner state, cache and MPC warm start), as a replay of the
    /// stretch from there would.
    pub fn stop(&mut self) {
        self.engine = None;
    }

    /// Whether the replayed car is driving (started and not stopped).
    pub fn driving(&self) -> bool {
        self.engine.is_some()
    }

    /// Starts the replayed car from the logged state of `f` (pose, speed, yaw rate, steering
    /// angle; the lateral speed of a steady turn at that yaw rate).
    fn start(&mut self, f: &LoggedFrame) -> bool {
        let (Some(pose), Some(v)) = (f.pose, f.vehicle.as_ref()) else { return false };
        let state = PlantState::steady(
            &self.vehicle,
            self.cfg.plant,
            (pose.x_m, pose.y_m, pose.yaw_rad),
            v.speed_mps,
            v.yaw_rate_rps,
            v.steering_wheel_angle_rad,
        );
        let start = Start { state, steer_angle_rad: v.steering_wheel_angle_rad, speed_mps: v.speed_mps };
        self.engine = Some(Engine::new(&self.stack, self.vehicle, self.cfg.loop_config(), start));
        true
    }

    /// Replays the step of logged frame `f` (the newest in `history`) with geometric
    /// re-perception; `next_speed` is the logged speed at the next frame (for the speed profile
    /// within the step). Image re-perception: [`Replay::sight`], the caller's network run, then
    /// [`Replay::advance`].
    pub fn step(&mut self, history: &FrameHistory, f: &LoggedFrame, next_speed: Option<f64>) {
        if let Some(sight) = self.sight(history, f) {
            self.advance(history, f, next_speed, &sight, None);
        }
    }

    /// The first half of a step: where the replayed car stands and which logged frame it
    /// re-perceives (starting the car at its first frame). `None`: no step this frame.
    pub fn sight(&mut self, history: &FrameHistory, f: &LoggedFrame) -> Option<Sight> {
        if self.engine.is_none() && !self.start(f) {
            return None;
        }
        let pose = self.engine.as_ref()?.pose();
        let src = match self.cfg.mapping {
            FrameMapping::SameTime => Some(f),
            FrameMapping::SameDistance => history.at_place(&pose, self.last_used, f.index),
        };
        let src = src.filter(|s| s.pose.is_some())?;
        let src_pose = src.pose?;
        self.last_used = src.index;
        Some(Sight { src: src.index, src_pose, pose })
    }

    /// The second half: perceives (`warped`, the image re-perception of `sight`, or else the
    /// logged lane points moved to the replayed pose), plans, controls and drives one frame.
    pub fn advance(
        &mut self,
        history: &FrameHistory,
        f: &LoggedFrame,
        next_speed: Option<f64>,
        sight: &Sight,
        warped: Option<alc_core::LanePerception>,
    ) {
        self.advance_seen(history, f, next_speed, sight, warped);
    }

    /// [`Replay::advance`], returning what the stack was given and decided (for followers).
    fn advance_seen(
        &mut self,
        history: &FrameHistory,
        f: &LoggedFrame,
        next_speed: Option<f64>,
        sight: &Sight,
        warped: Option<alc_core::LanePerception>,
    ) -> Option<Seen> {
        let src = history.frame(sight.src, f)?;
        let engine = self.engine.as_mut()?;
        let (pose, src_pose) = (sight.pose, sight.src_pose);
        self.image_steps += u64::from(warped.is_some());
        let mut frame = warped.unwrap_or_else(|| reproject(&src.perception, &src_pose, &pose));
        frame.header.stamp = f.stamp;
        // The logged speed profile over the step (linear between this frame and the next).
        let cruise = f.vehicle.as_ref().map_or(engine.speed_mps(), |v| v.speed_mps);
        let next = next_speed.unwrap_or(cruise);
        let step =
            engine.step(f.stamp, Some(&frame), &|i| cruise + i as f64 / TICKS_PER_FRAME as f64 * (next - cruise));
        let ctx = PlanContext { pose, t: f.stamp, speed_mps: step.speed_mps, cruise_mps: cruise, dt_s: FRAME_S };
        let d = &step.decision;
        if !d.mpc_status.is_ok() {
            self.mpc_failures += 1;
        }
        self.steps.push(ReplayStep {
            t: f.stamp,
            pose,
            speed_mps: step.speed_mps,
            steer_cmd_rad: d.steer_cmd_rad,
            steer_angle_rad: step.steer_angle_rad,
            mpc_status: d.mpc_status,
            used_frame: src.index,
            confidence: d.confidence,
            low_confidence: d.low_confidence,
            source: d.source,
            desired_y_m: d.desired_y_m(),
            s_m: step.driven_m,
        });
        Some(Seen { frame, ctx, decision: step.decision })
    }
}

#[cfg(test)]
mod follow_tests {
    use super::*;
    use alc_control::VehicleParams;
    use alc_plan::MitigationConfig;

    #[test]
    fn the_variants_follow_the_paper_replay_that_drives_the_same_engine() {
        let paper = MitigationConfig::paper();
        let replays: Vec<Replay> = Pipeline::ALL
            .iter()
            .map(|p| Replay::new(*p, p.stack(&paper), ReplayConfig::default(), VehicleParams::rav4()))
            .collect();
        let follow = followers(&replays, true);
        let leader_of = |name: &str| {
            let i = replays.iter().position(|r| r.pipeline.name() == name).expect("registered");
            follow[i].as_ref().map(|f| replays[f.leader].pipeline.name())
        };
        // OpenPilot's stack and the one variant without speed adaptation run other engines.
        assert_eq!(leader_of("openpilot"), None);
        assert_eq!(leader_of("mitigated"), None);
        assert_eq!(leader_of("no-speed-adaptation"), None);
        for v in ["no-cache", "no-bounds", "literal-alg2", "centred-bounds", "hold-blend", "hold-best"] {
            assert_eq!(leader_of(v), Some("mitigated"), "{v}");
        }
        assert!(followers(&replays, false).iter().all(Option::is_none), "sharing off");
    }
}
