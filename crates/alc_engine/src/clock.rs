//! The closed loop's clock: the stack (perception, planner, MPC) at 20 Hz, the plant at
//! 100 Hz, five plant ticks per frame. Tick times are integer nanoseconds, so a command's due
//! time and the tick that applies it compare exactly.

use alc_core::TimeNs;

/// Planner period, s (20 Hz).
pub const FRAME_S: f64 = 0.05;
/// Plant period, s (100 Hz).
pub const PLANT_S: f64 = 0.01;
/// Planner period, ns.
pub const FRAME_NS: i64 = 50_000_000;
/// Plant period, ns.
pub const PLANT_NS: i64 = 10_000_000;
/// Plant ticks per frame.
pub const TICKS_PER_FRAME: usize = 5;

/// The start of plant tick `i` of the frame that starts at `t`.
pub fn tick_start(t: TimeNs, i: usize) -> TimeNs {
    TimeNs(t.0 + i as i64 * PLANT_NS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_periods_agree() {
        assert_eq!(FRAME_NS, TICKS_PER_FRAME as i64 * PLANT_NS);
        assert_eq!(TimeNs::from_secs_f64(FRAME_S).0, FRAME_NS);
        assert_eq!(TimeNs::from_secs_f64(PLANT_S).0, PLANT_NS);
        assert_eq!(FRAME_S / TICKS_PER_FRAME as f64, PLANT_S);
        assert_eq!(tick_start(TimeNs(7), 3), TimeNs(7 + 30_000_000));
    }
}
