//! Driver intent: the lane changes and steering overrides of a drive, from the logged plan's
//! lane-change state and the vehicle state's `driver_override`.
//!
//! OpenPilot's lane-change assist: `pre_lane_change` is the blinker alone (waiting for the
//! driver's nudge on the wheel); the change runs from `starting` to the end of `finishing`. A
//! press while the blinker waits is the nudge that confirms the change and belongs to it; a
//! press at any other time is an override. A confidence drop or a deviation during a change or
//! an override — and for [`CHANGE_SETTLE_S`] / [`OVERRIDE_SETTLE_S`] after it, while the car
//! settles in its lane — is the driver's: it is attributed to the action, and the window
//! detector judges those frames by σ_total alone ([`crate::WindowDetector::push_during_intent`]).

use alc_core::{LaneChange, LaneChangeDirection, LaneChangeState, TimeNs};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// After a lane change ends the car is within half a metre of the new lane's centre and the
/// lines are back (OpenPilot ends `finishing` when their probability has faded back in); this
/// long after it, a deviation is lane centering's again, s.
pub const CHANGE_SETTLE_S: f64 = 1.0;
/// After the driver lets go of the wheel, lane centering takes the car back to the centre
/// within about this long (the MPC's 2.5 s horizon), s.
pub const OVERRIDE_SETTLE_S: f64 = 2.0;

/// What the driver was doing at a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    LaneChange(LaneChangeDirection),
    Override,
}

/// A driver action at a frame: the action itself, or the car settling after it. A deviation
/// during the action is the driver's (never a departure); while settling, confidence drops are
/// still attributed to it, but the car is lane centering's again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Intent {
    pub action: Action,
    pub settling: bool,
}

impl Intent {
    /// The frames.parquet spelling.
    pub fn name(self) -> &'static str {
        match (self.action, self.settling) {
            (Action::LaneChange(LaneChangeDirection::Left), false) => "lane_change_left",
            (Action::LaneChange(LaneChangeDirection::Right), false) => "lane_change_right",
            (Action::LaneChange(LaneChangeDirection::None), false) => "lane_change",
            (Action::LaneChange(_), true) => "settling_after_lane_change",
            (Action::Override, false) => "override",
            (Action::Override, true) => "settling_after_override",
        }
    }

    /// The driver, not lane centering, has the car.
    pub fn acting(self) -> bool {
        !self.settling
    }
}

/// One lane change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct LaneChangeEvent {
    /// `left` or `right` (`none` where the log gave no side).
    pub direction: String,
    /// When the blinker came on (`pre_lane_change`), if the log shows it.
    pub blinker_time_ns: Option<TimeNs>,
    /// First and last frame of the change (`starting` … end of `finishing`).
    pub start_time_ns: TimeNs,
    pub end_time_ns: TimeNs,
    /// Reached `finishing`: the car is in the new lane, which is the reference from then on.
    pub completed: bool,
    /// The driver's nudge on the wheel confirmed it.
    pub nudge: bool,
    /// Lowest confidence during the change and its settling, and the frames below the
    /// detector's threshold there: what the change explains.
    pub min_confidence: Option<f64>,
    pub low_confidence_frames: u64,
}

/// One steering override.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct OverrideEvent {
    pub start_time_ns: TimeNs,
    pub end_time_ns: TimeNs,
    pub duration_s: f64,
    pub min_confidence: Option<f64>,
    pub low_confidence_frames: u64,
}

/// Follows the driver frame by frame.
#[derive(Debug, Default)]
pub struct IntentTracker {
    /// Confidence below this is counted as a drop the action explains.
    low_confidence: f64,
    blinker: Option<(TimeNs, bool)>,
    /// The change under way, with its side.
    change: Option<(LaneChangeEvent, LaneChangeDirection)>,
    over: Option<OverrideEvent>,
    /// Settling after the last closed action: until when, and what it was.
    settle: Option<(TimeNs, Action)>,
    /// Completed changes left minus right.
    lane: i32,
    pub lane_changes: Vec<LaneChangeEvent>,
    pub overrides: Vec<OverrideEvent>,
}

fn note_confidence(min: &mut Option<f64>, low: &mut u64, confidence: Option<f64>, threshold: f64) {
    if let Some(c) = confidence.filter(|c| c.is_finite()) {
        *min = Some(min.map_or(c, |m| m.min(c)));
        if c < threshold {
            *low += 1;
        }
    }
}

impl IntentTracker {
    /// `low_confidence`: the detector's threshold (a drop below it is counted as explained).
    pub fn new(low_confidence: f64) -> IntentTracker {
        IntentTracker { low_confidence, ..Default::default() }
    }

    /// Adds a frame: its lane-change state, whether the driver steered since the last frame, and
    /// its confidence. Returns what the driver was doing (or settling from) at it.
    pub fn push(&mut self, t: TimeNs, lc: LaneChange, pressed: bool, confidence: Option<f64>) -> Option<Intent> {
        let thr = self.low_confidence;
        // The blinker, and a press while it waits: the nudge.
        match lc.state {
            LaneChangeState::PreLaneChange => {
                let b = self.blinker.get_or_insert((t, false));
                b.1 |= pressed;
            }
            LaneChangeState::Off => self.blinker = None,
            _ => {}
        }
        let mut intent = None;
        if lc.state.changing() {
            let (blinker, nudge) = match self.blinker.take() {
                Some((b, n)) => (Some(b), n),
                None => (None, false),
            };
            let (c, _) = self.change.get_or_insert_with(|| {
                let event = LaneChangeEvent {
                    direction: lc.direction.name().to_owned(),
                    blinker_time_ns: blinker,
                    start_time_ns: t,
                    end_time_ns: t,
                    completed: false,
                    nudge,
                    min_confidence: None,
                    low_confidence_frames: 0,
                };
                (event, lc.direction)
            });
            c.end_time_ns = t;
            c.completed |= lc.state == LaneChangeState::Finishing;
            note_confidence(&mut c.min_confidence, &mut c.low_confidence_frames, confidence, thr);
            intent = Some(Intent { action: Action::LaneChange(lc.direction), settling: false });
        } else if let Some((c, side)) = self.change.take() {
            let until = TimeNs(c.end_time_ns.0 + TimeNs::from_secs_f64(CHANGE_SETTLE_S).0);
            self.settle = Some((until, Action::LaneChange(side)));
            if c.completed {
                self.lane += side.sign() as i32;
            }
            self.lane_changes.push(c);
        }
        // A press outside a change and its blinker is an override.
        let overriding = pressed && intent.is_none() && lc.state != LaneChangeState::PreLaneChange;
        if overriding {
            let o = self.over.get_or_insert(OverrideEvent {
                start_time_ns: t,
                end_time_ns: t,
                duration_s: 0.0,
                min_confidence: None,
                low_confidence_frames: 0,
            });
            o.end_time_ns = t;
            o.duration_s = t.secs_since(o.start_time_ns);
            note_confidence(&mut o.min_confidence, &mut o.low_confidence_frames, confidence, thr);
            intent = Some(Intent { action: Action::Override, settling: false });
        } else if let Some(o) = self.over.take() {
            self.settle =
                Some((TimeNs(o.end_time_ns.0 + TimeNs::from_secs_f64(OVERRIDE_SETTLE_S).0), Action::Override));
            self.overrides.push(o);
        }
        if pressed && lc.state == LaneChangeState::PreLaneChange {
            // The nudge: the change's own (it is about to start).
            intent = Some(Intent { action: Action::LaneChange(lc.direction), settling: false });
        }
        if intent.is_none()
            && let Some((until, action)) = self.settle
        {
            if t <= until {
                let last = match action {
                    Action::LaneChange(_) => {
                        self.lane_changes.last_mut().map(|c| (&mut c.min_confidence, &mut c.low_confidence_frames))
                    }
                    Action::Override => {
                        self.overrides.last_mut().map(|o| (&mut o.min_confidence, &mut o.low_confidence_frames))
                    }
                };
                if let Some((min, low)) = last {
                    note_confidence(min, low, confidence, thr);
                }
                intent = Some(Intent { action, settling: true });
            } else {
                self.settle = None;
            }
        }
        intent
    }

    /// The lane the car is in, counted from its first: completed changes left minus right.
    pub fn completed(&self) -> i32 {
        self.lane
    }

    /// Closes what is open at the end of the log.
    pub fn finish(&mut self) {
        if let Some((c, _)) = self.change.take() {
            self.lane_changes.push(c);
        }
        if let Some(o) = self.over.take() {
            self.overrides.push(o);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lc(state: LaneChangeState, direction: LaneChangeDirection) -> LaneChange {
        LaneChange { state, direction }
    }

    #[test]
    fn the_nudge_belongs_to_the_change_and_a_later_press_is_an_override() {
        use LaneChangeDirection::*;
        use LaneChangeState::*;
        let mut tr = IntentTracker::new(0.9);
        let mut seen = Vec::new();
        for k in 0..200 {
            let t = TimeNs(k * 50_000_000);
            let (state, pressed) = match k {
                10..=21 => (PreLaneChange, (18..=21).contains(&k)),
                22..=60 => (Starting, false),
                61..=80 => (Finishing, false),
                150..=160 => (Off, true),
                _ => (Off, false),
            };
            let dir = if (10..=80).contains(&k) { Left } else { None };
            let conf = if (30..=50).contains(&k) { 0.2 } else { 0.99 };
            seen.push(tr.push(t, lc(state, dir), pressed, Some(conf)));
        }
        tr.finish();
        assert_eq!(tr.lane_changes.len(), 1);
        let c = &tr.lane_changes[0];
        assert_eq!((c.direction.as_str(), c.completed, c.nudge), ("left", true, true));
        assert_eq!((c.start_time_ns, c.end_time_ns), (TimeNs(22 * 50_000_000), TimeNs(80 * 50_000_000)));
        assert_eq!(c.blinker_time_ns, Some(TimeNs(10 * 50_000_000)));
        assert_eq!((c.min_confidence, c.low_confidence_frames), (Some(0.2), 21));
        assert_eq!(tr.overrides.len(), 1, "the nudge is not an override");
        assert_eq!(tr.overrides[0].start_time_ns, TimeNs(150 * 50_000_000));
        assert_eq!(tr.completed(), 1);
        // The blinker alone is nothing; the nudge, the change and its settling are the change's.
        let acting = |action| Some(Intent { action, settling: false });
        let settling = |action| Some(Intent { action, settling: true });
        assert_eq!(seen[12], Option::None);
        assert_eq!(seen[19], acting(Action::LaneChange(Left)));
        assert_eq!(seen[50], acting(Action::LaneChange(Left)));
        assert_eq!(seen[100], settling(Action::LaneChange(Left)), "settling 1 s after the end");
        assert_eq!(seen[110], Option::None);
        assert_eq!(seen[155], acting(Action::Override));
        assert_eq!(seen[195], settling(Action::Override), "settling 2 s after the press");
    }
}
