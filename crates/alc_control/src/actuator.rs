//! The steering actuator: a transport delay and a steering-wheel rate limit between the
//! commanded and the actual steering-wheel angle (rad, +left).

use alc_core::TimeNs;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Actuator {
    pub delay: TimeNs,
    pub rate_limit_rps: f64,
    queue: VecDeque<(TimeNs, f64)>,
    target_rad: f64,
    /// The actual steering-wheel angle.
    pub angle_rad: f64,
}

impl Actuator {
    pub fn new(delay_s: f64, rate_limit_rps: f64, angle_rad: f64) -> Self {
        Actuator {
            delay: TimeNs::from_secs_f64(delay_s),
            rate_limit_rps,
            queue: VecDeque::new(),
            target_rad: angle_rad,
            angle_rad,
        }
    }

    /// A command issued at `t`; it reaches the actuator after the delay.
    pub fn command(&mut self, t: TimeNs, angle_rad: f64) {
        self.queue.push_back((TimeNs(t.0 + self.delay.0), angle_rad));
    }

    /// Advances to `t` by `dt_s`: the newest command due takes effect, the angle moves towards
    /// it at most at the rate limit. Returns the actual angle.
    pub fn step(&mut self, t: TimeNs, dt_s: f64) -> f64 {
        while self.queue.front().is_some_and(|(due, _)| *due <= t) {
            if let Some((_, a)) = self.queue.pop_front() {
                self.target_rad = a;
            }
        }
        let max = self.rate_limit_rps * dt_s;
        self.angle_rad += (self.target_rad - self.angle_rad).clamp(-max, max);
        self.angle_rad
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delay_then_rate_limited_ramp() {
        let mut a = Actuator::new(0.12, (0.25f64).to_radians() / 0.01, 0.0);
        a.command(TimeNs(0), 0.1);
        let mut t = TimeNs(0);
        for _ in 0..11 {
            t = TimeNs(t.0 + 10_000_000);
            assert_eq!(a.step(t, 0.01), 0.0, "nothing before the delay");
        }
        t = TimeNs(t.0 + 10_000_000);
        let first = a.step(t, 0.01);
        assert!((first - (0.25f64).to_radians()).abs() < 1e-12, "one rate-limited step: {first}");
        for _ in 0..100 {
            t = TimeNs(t.0 + 10_000_000);
            a.step(t, 0.01);
        }
        assert!((a.angle_rad - 0.1).abs() < 1e-12);
    }
}
