//! Time in nanoseconds.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::fmt;

/// A point in time or a duration in nanoseconds. Which clock it is on (MCAP `log_time`,
/// `publish_time`, a header stamp) is said by the field that holds it, never mixed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize, JsonSchema)]
#[serde(transparent)]
pub struct TimeNs(pub i64);

impl TimeNs {
    /// Nanoseconds per second.
    pub const NS_PER_S: i64 = 1_000_000_000;

    /// From a ROS-style `(sec, nanosec)` pair. `None` when it does not fit an `i64`.
    pub fn from_sec_nanosec(sec: i64, nanosec: i64) -> Option<Self> {
        sec.checked_mul(Self::NS_PER_S).and_then(|ns| ns.checked_add(nanosec)).map(TimeNs)
    }

    /// From an unsigned container timestamp (MCAP, rosbag2). `None` above `i64::MAX`
    /// (the year 2262), which no real log reaches.
    pub fn from_u64(ns: u64) -> Option<Self> {
        i64::try_from(ns).ok().map(TimeNs)
    }

    /// From seconds; rounds to the nearest nanosecond.
    pub fn from_secs_f64(secs: f64) -> Self {
        TimeNs((secs * 1e9).round() as i64)
    }

    /// Seconds as `f64`.
    pub fn as_secs_f64(self) -> f64 {
        self.0 as f64 * 1e-9
    }

    /// Split into whole seconds and the nanoseconds remainder (`0..1e9`), as ROS stamps do.
    pub fn to_sec_nanosec(self) -> (i64, u32) {
        let sec = self.0.div_euclid(Self::NS_PER_S);
        let nsec = self.0.rem_euclid(Self::NS_PER_S) as u32;
        (sec, nsec)
    }

    /// Seconds from `start` to `self` (negative when `self` is earlier).
    pub fn secs_since(self, start: TimeNs) -> f64 {
        (self.0 - start.0) as f64 * 1e-9
    }

    /// `self - earlier`, saturating.
    pub fn saturating_sub(self, earlier: TimeNs) -> TimeNs {
        TimeNs(self.0.saturating_sub(earlier.0))
    }
}

impl fmt::Display for TimeNs {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (sec, nsec) = self.to_sec_nanosec();
        write!(f, "{sec}.{nsec:09}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn sec_nanosec_round_trip_negative() {
        let t = TimeNs(-1);
        assert_eq!(t.to_sec_nanosec(), (-1, 999_999_999));
        assert_eq!(TimeNs::from_sec_nanosec(-1, 999_999_999), Some(t));
        assert_eq!(t.to_string(), "-1.999999999");
    }

    #[test]
    fn overflow_is_none() {
        assert_eq!(TimeNs::from_u64(u64::MAX), None);
        assert_eq!(TimeNs::from_sec_nanosec(i64::MAX, 0), None);
    }

    proptest! {
        #[test]
        fn round_trip(ns in any::<i64>()) {
            let (s, n) = TimeNs(ns).to_sec_nanosec();
            prop_assert_eq!(TimeNs::from_sec_nanosec(s, i64::from(n)), Some(TimeNs(ns)));
        }
    }
}
