//! The driver in a simulated drive: lane changes through OpenPilot's lane-change assist, and
//! steering overrides.
//!
//! A lane change runs as OpenPilot's assist runs it (`desire_helper.py`, v0.6.6
//! `pathplanner.py`): the blinker (`pre_lane_change`) until the driver's nudge on the wheel
//! confirms it, then `starting`: the lines' probabilities fade out at 2/s (`lane_change_ll_prob`)
//! while the path leads to the target lane's centre, until the car is within
//! [`FINISH_WITHIN_M`] of it and the lines are faded; then `finishing`: the lines fade back in
//! at 1/s, and the change is over when they are back. An override is the driver's own steering
//! angle added at the wheel for its duration (`steeringPressed` while it lasts).

use alc_core::{LaneChange, LaneChangeDirection, LaneChangeState};

/// Blinker on to the driver's nudge, s.
pub const NUDGE_AFTER_S: f64 = 0.6;
/// The nudge's duration, s, and its angle at the wheel, rad (towards the change).
pub const NUDGE_S: f64 = 0.3;
pub const NUDGE_RAD: f64 = 0.01;
/// `starting` ends when the car is this close to the target lane's centre, m.
pub const FINISH_WITHIN_M: f64 = 0.5;
/// A change that has not reached its lane after this long is finished where it is, s.
pub const ABORT_AFTER_S: f64 = 10.0;
/// The time the lane change's path takes on the road from the car to the target lane's centre,
/// s (at least 40 m): OpenPilot's changes take about 3–5 s.
pub const CHANGE_S: f64 = 4.0;

/// A lane change the driver asks for: the blinker from `at_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LaneChangeSpec {
    pub at_s: f64,
    pub direction: LaneChangeDirection,
}

/// The driver steering: `steer_rad` at the wheel (+left) from `at_s` for `duration_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OverrideSpec {
    pub at_s: f64,
    pub duration_s: f64,
    pub steer_rad: f64,
}

/// What the driver does at one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriverFrame {
    pub lane_change: LaneChange,
    /// Scale of the perceived lines' probabilities.
    pub ll_prob: f64,
    /// The target lane's centre, m from the reference lane (+left), while changing.
    pub target_m: Option<f64>,
    /// While changing: where on the road (distance, offset) the change started.
    pub start: Option<(f64, f64)>,
    /// The driver's angle at the wheel, rad (+left).
    pub steer_rad: f64,
    /// `steeringPressed`.
    pub pressed: bool,
    /// The centre of the lane the driver is in, m from the reference lane: the target lane's
    /// once the change is finishing (a car that drifts across a line has not changed lanes).
    pub lane_centre_m: f64,
}

/// The driver's state over a drive.
#[derive(Debug, Clone)]
pub struct Driver {
    changes: Vec<LaneChangeSpec>,
    overrides: Vec<OverrideSpec>,
    next: usize,
    state: LaneChangeState,
    direction: LaneChangeDirection,
    since_s: f64,
    ll_prob: f64,
    target_m: f64,
    start: (f64, f64),
    lane_centre_m: f64,
}

impl Driver {
    pub fn new(mut changes: Vec<LaneChangeSpec>, overrides: Vec<OverrideSpec>) -> Driver {
        changes.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        Driver {
            changes,
            overrides,
            next: 0,
            state: LaneChangeState::Off,
            direction: LaneChangeDirection::None,
            since_s: 0.0,
            ll_prob: 1.0,
            target_m: 0.0,
            start: (0.0, 0.0),
            lane_centre_m: 0.0,
        }
    }

    /// Advances to the frame at `t_s` (frames `dt_s` apart); the car is at road distance `s_m`
    /// and offset `car_m` from the reference lane.
    pub fn step(&mut self, t_s: f64, dt_s: f64, (s_m, car_m): (f64, f64), lane_width_m: f64) -> DriverFrame {
        let mut nudge = false;
        match self.state {
            LaneChangeState::Off => {
                if let Some(c) = self.changes.get(self.next).filter(|c| t_s + 1e-9 >= c.at_s) {
                    self.next += 1;
                    self.state = LaneChangeState::PreLaneChange;
                    self.direction = c.direction;
                    self.since_s = t_s;
                }
            }
            LaneChangeState::PreLaneChange => {
                let waited = t_s - self.since_s;
                nudge = waited + 1e-9 >= NUDGE_AFTER_S && waited + 1e-9 < NUDGE_AFTER_S + NUDGE_S;
                if waited + 1e-9 >= NUDGE_AFTER_S + NUDGE_S {
                    self.state = LaneChangeState::Starting;
                    self.target_m = self.lane_centre_m + self.direction.sign() * lane_width_m;
                    self.start = (s_m, car_m);
                    self.since_s = t_s;
                }
            }
            LaneChangeState::Starting => {
                self.ll_prob = (self.ll_prob - 2.0 * dt_s).max(0.0);
                let arrived = (car_m - self.target_m).abs() < FINISH_WITHIN_M && self.ll_prob < 0.01;
                if arrived || t_s - self.since_s > ABORT_AFTER_S {
                    self.state = LaneChangeState::Finishing;
                    // Where the car is now: the target lane, or the old one if it did not get far.
                    self.lane_centre_m = if (car_m - self.target_m).abs() < lane_width_m / 2.0 {
                        self.target_m
                    } else {
                        self.lane_centre_m
                    };
                }
            }
            LaneChangeState::Finishing => {
                self.ll_prob = (self.ll_prob + dt_s).min(1.0);
                if self.ll_prob > 0.99 {
                    self.ll_prob = 1.0;
                    self.state = LaneChangeState::Off;
                    self.direction = LaneChangeDirection::None;
                }
            }
        }
        let steering = self.overrides.iter().find(|o| t_s + 1e-9 >= o.at_s && t_s < o.at_s + o.duration_s);
        let steer_rad = match steering {
            Some(o) => o.steer_rad,
            None if nudge => NUDGE_RAD * self.direction.sign(),
            None => 0.0,
        };
        DriverFrame {
            lane_change: LaneChange { state: self.state, direction: self.direction },
            ll_prob: self.ll_prob,
            target_m: self.state.changing().then_some(self.target_m),
            start: self.state.changing().then_some(self.start),
            steer_rad,
            pressed: steering.is_some() || nudge,
            lane_centre_m: self.lane_centre_m,
        }
    }
}

/// Parses `AT:left,AT:right,…` (seconds from the start and the side).
pub fn parse_lane_changes(text: &str) -> Result<Vec<LaneChangeSpec>, String> {
    items(text)
        .map(|item| {
            let (at, side) = item.split_once(':').ok_or_else(|| format!("`{item}` is not AT:left or AT:right"))?;
            let direction = match side.trim() {
                "left" => LaneChangeDirection::Left,
                "right" => LaneChangeDirection::Right,
                other => return Err(format!("`{other}` in `{item}` is not left or right")),
            };
            Ok(LaneChangeSpec { at_s: seconds(at, item)?, direction })
        })
        .collect()
}

/// Parses `AT:DURATION:DEG,…` (seconds from the start, seconds, degrees at the wheel, +left).
pub fn parse_overrides(text: &str) -> Result<Vec<OverrideSpec>, String> {
    items(text)
        .map(|item| {
            let parts: Vec<&str> = item.split(':').collect();
            let [at, duration, deg] = parts[..] else {
                return Err(format!("`{item}` is not AT:DURATION:DEG"));
            };
            let deg: f64 = deg.trim().parse().map_err(|_| format!("`{deg}` in `{item}` is not a number of degrees"))?;
            if !(deg.is_finite() && deg.abs() <= 90.0) {
                return Err(format!("{deg}° in `{item}` is not a driver's steering input (|angle| ≤ 90°)"));
            }
            let duration_s = seconds(duration, item)?;
            if duration_s <= 0.0 {
                return Err(format!("the duration in `{item}` must be positive"));
            }
            Ok(OverrideSpec { at_s: seconds(at, item)?, duration_s, steer_rad: deg.to_radians() })
        })
        .collect()
}

fn items(text: &str) -> impl Iterator<Item = &str> {
    text.split(',').map(str::trim).filter(|s| !s.is_empty())
}

fn seconds(raw: &str, item: &str) -> Result<f64, String> {
    match raw.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("`{raw}` in `{item}` is not a time in seconds")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lane_change_runs_blinker_nudge_starting_finishing_off() {
        let mut d = Driver::new(vec![LaneChangeSpec { at_s: 1.0, direction: LaneChangeDirection::Left }], vec![]);
        let mut states = Vec::new();
        let mut car = 0.0;
        for k in 0..400 {
            let t = k as f64 * 0.05;
            let f = d.step(t, 0.05, (t * 25.0, car), 3.6);
            if let Some(target) = f.target_m {
                assert_eq!(target, 3.6);
                car += (target - car) * 0.05;
            }
            if states.last() != Some(&f.lane_change.state) {
                states.push(f.lane_change.state);
            }
            if f.pressed {
                assert!(f.lane_change.state == LaneChangeState::PreLaneChange && f.steer_rad > 0.0);
            }
        }
        use LaneChangeState::*;
        assert_eq!(states, vec![Off, PreLaneChange, Starting, Finishing, Off]);
        assert!((car - 3.6).abs() < FINISH_WITHIN_M);
        assert_eq!(d.step(21.0, 0.05, (0.0, car), 3.6).lane_centre_m, 3.6);
    }

    #[test]
    fn specs_parse_and_bad_ones_are_named() {
        let c = parse_lane_changes("12:left, 30.5:right").expect("parses");
        assert_eq!(c[1], LaneChangeSpec { at_s: 30.5, direction: LaneChangeDirection::Right });
        assert!(parse_lane_changes("12:up").expect_err("bad side").contains("`up`"));
        let o = parse_overrides("20:0.6:-3").expect("parses");
        assert!((o[0].steer_rad + 3f64.to_radians()).abs() < 1e-12);
        assert!(parse_overrides("20:0:3").expect_err("zero duration").contains("positive"));
        assert!(parse_overrides("20:1").is_err());
        assert!(parse_lane_changes("").expect("empty").is_empty());
    }
}
