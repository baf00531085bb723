//! The lane-departure criterion: a car of width `w` centred `d` from the centre of a lane of
//! width `W` touches a line when `|d| > (W − w)/2` (DESIGN.md §5.7; highway: (3.6 − 2.13)/2 =
//! 0.735 m).

/// The highway lane width the paper and DRP evaluate on, m.
pub const HIGHWAY_LANE_WIDTH_M: f64 = 3.6;

/// |deviation from the lane centre| beyond which a car of `vehicle_width_m` leaves a lane of
/// `lane_width_m`, m.
pub fn departure_threshold_m(lane_width_m: f64, vehicle_width_m: f64) -> f64 {
    (lane_width_m - vehicle_width_m) / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn highway_threshold() {
        assert!((departure_threshold_m(HIGHWAY_LANE_WIDTH_M, 2.13) - 0.735).abs() < 1e-12);
        // Local roads (DESIGN.md): a 2.7 m lane.
        assert!((departure_threshold_m(2.7, 2.13) - 0.285).abs() < 1e-12);
    }
}
