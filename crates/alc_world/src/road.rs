//! Road geometry: the lane centre as a planar curve sampled by arc length, in a world frame
//! (x east/forward, y north/left, m; headings counter-clockwise from +x, rad).
//!
//! Built from a curvature profile (straight roads, curves with clothoid transitions) or from a
//! recorded trace (resampled by arc length). Lines sit at constant lateral offsets from the
//! centre (+left).

use serde::{Deserialize, Serialize};

/// Arc-length spacing of the samples, m.
pub const DS_M: f64 = 0.5;

/// One sample of the lane centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RoadSample {
    pub s_m: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub heading_rad: f64,
    pub curvature_per_m: f64,
}

/// A point's place relative to the road.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    pub s_m: f64,
    /// Signed offset from the lane centre, m (+left).
    pub lateral_m: f64,
    pub heading_rad: f64,
    pub curvature_per_m: f64,
    /// Index of the sample before `s_m` (a hint for the next projection).
    pub index: usize,
    /// Euclidean distance of the point from the sampled centre polyline, m (unsigned; unlike
    /// `lateral_m` it does not depend on the smoothed heading).
    pub distance_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Road {
    pub name: String,
    pub lane_width_m: f64,
    samples: Vec<RoadSample>,
}

impl Road {
    /// Integrates a curvature profile `kappa(s)` from the origin heading along +x.
    pub fn from_curvature(name: &str, length_m: f64, lane_width_m: f64, kappa: impl Fn(f64) -> f64) -> Road {
        let n = (length_m / DS_M).ceil() as usize + 1;
        let mut samples = Vec::with_capacity(n);
        let (mut x, mut y, mut h) = (0.0, 0.0, 0.0);
        for i in 0..n {
            let s = i as f64 * DS_M;
            let k = kappa(s);
            samples.push(RoadSample { s_m: s, x_m: x, y_m: y, heading_rad: h, curvature_per_m: k });
            // Chord of an arc with the step's mean curvature: exact for arcs.
            let k_mid = kappa(s + DS_M / 2.0);
            let dh = k_mid * DS_M;
            let chord = if dh.abs() > 1e-12 { 2.0 * (dh / 2.0).sin() / k_mid } else { DS_M };
            x += chord * (h + dh / 2.0).cos();
            y += chord * (h + dh / 2.0).sin();
            h += dh;
        }
        Road { name: name.to_owned(), lane_width_m, samples }
    }

    /// A straight road along +x.
    pub fn straight(length_m: f64, lane_width_m: f64) -> Road {
        Road::from_curvature("straight", length_m, lane_width_m, |_| 0.0)
    }

    /// A straight lead-in, a clothoid transition, then a constant curve of `curvature_per_m`
    /// (+left).
    pub fn curved(length_m: f64, lane_width_m: f64, lead_in_m: f64, transition_m: f64, curvature_per_m: f64) -> Road {
        Road::from_curvature("curved", length_m, lane_width_m, move |s| {
            if s < lead_in_m {
                0.0
            } else if s < lead_in_m + transition_m {
                curvature_per_m * (s - lead_in_m) / transition_m
            } else {
                curvature_per_m
            }
        })
    }

    /// Resamples a recorded planar trace by arc length; headings from the chord directions,
    /// curvature from the heading change over ±`smooth_m`. Extends the end straight by
    /// `extend_m` so that look-ahead never runs off the road.
    pub fn from_trace(
        name: &str,
        points: &[(f64, f64)],
        lane_width_m: f64,
        smooth_m: f64,
        extend_m: f64,
    ) -> Option<Road> {
        let mut s_acc = vec![0.0];
        for w in points.windows(2) {
            let d = ((w[1].0 - w[0].0).powi(2) + (w[1].1 - w[0].1).powi(2)).sqrt();
            s_acc.push(s_acc.last().copied().unwrap_or(0.0) + d);
        }
        let total = *s_acc.last()?;
        if points.len() < 3 || total < 10.0 {
            return None;
        }
        let at = |s: f64| -> (f64, f64) {
            let i = s_acc.partition_point(|&v| v <= s).clamp(1, points.len() - 1);
            let (s0, s1) = (s_acc[i - 1], s_acc[i]);
            let t = if s1 > s0 { ((s - s0) / (s1 - s0)).clamp(0.0, 1.0) } else { 0.0 };
            (
                points[i - 1].0 + t * (points[i].0 - points[i - 1].0),
                points[i - 1].1 + t * (points[i].1 - points[i - 1].1),
            )
        };
        let n = (total / DS_M).floor() as usize + 1;
        let xy: Vec<(f64, f64)> = (0..n).map(|i| at(i as f64 * DS_M)).collect();
        let heading_at = |i: usize| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            (xy[b].1 - xy[a].1).atan2(xy[b].0 - xy[a].0)
        };
        let mut headings: Vec<f64> = (0..n).map(heading_at).collect();
        for i in 1..n {
            let d = headings[i] - headings[i - 1];
            headings[i] -= (d / std::f64::consts::TAU).round() * std::f64::consts::TAU;
        }
        let w = ((smooth_m / DS_M).round() as usize).max(1);
        let mut samples: Vec<RoadSample> = (0..n)
            .map(|i| {
                let (a, b) = (i.saturating_sub(w), (i + w).min(n - 1));
                let k = if b > a { (headings[b] - headings[a]) / ((b - a) as f64 * DS_M) } else { 0.0 };
                RoadSample {
                    s_m: i as f64 * DS_M,
                    x_m: xy[i].0,
                    y_m: xy[i].1,
                    heading_rad: headings[i],
                    curvature_per_m: k,
                }
            })
            .collect();
        let last = *samples.last()?;
        let extra = (extend_m / DS_M).ceil() as usize;
        for j in 1..=extra {
            let d = j as f64 * DS_M;
            samples.push(RoadSample {
                s_m: last.s_m + d,
                x_m: last.x_m + d * last.heading_rad.cos(),
                y_m: last.y_m + d * last.heading_rad.sin(),
                heading_rad: last.heading_rad,
                curvature_per_m: 0.0,
            });
        }
        Some(Road { name: name.to_owned(), lane_width_m, samples })
    }

    /// The lane centre along a driven track (a logged trajectory, or the centre points a log
    /// gives): points closer than 0.1 m to the previous are dropped (a stopped car), the rest
    /// resampled as [`Road::from_trace`] with 5 m heading smoothing and 300 m of straight
    /// extension. `None` as `from_trace`.
    pub fn from_track(name: &str, points: &[(f64, f64)], lane_width_m: f64) -> Option<Road> {
        let mut kept: Vec<(f64, f64)> = Vec::with_capacity(points.len());
        for &p in points {
            if kept.last().is_none_or(|q| (p.0 - q.0).hypot(p.1 - q.1) > 0.1) {
                kept.push(p);
            }
        }
        Road::from_trace(name, &kept, lane_width_m, 5.0, 300.0)
    }

    pub fn length_m(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.s_m)
    }

    pub fn samples(&self) -> &[RoadSample] {
        &self.samples
    }

    /// The centre at arc length `s` (clamped to the road), linearly interpolated.
    pub fn at(&self, s: f64) -> RoadSample {
        let s = s.clamp(0.0, self.length_m());
        let i = ((s / DS_M).floor() as usize).min(self.samples.len().saturating_sub(2));
        let (a, b) = (&self.samples[i], &self.samples[(i + 1).min(self.samples.len() - 1)]);
        let t = ((s - a.s_m) / DS_M).clamp(0.0, 1.0);
        RoadSample {
            s_m: s,
            x_m: a.x_m + t * (b.x_m - a.x_m),
            y_m: a.y_m + t * (b.y_m - a.y_m),
            heading_rad: a.heading_rad + t * (b.heading_rad - a.heading_rad),
            curvature_per_m: a.curvature_per_m + t * (b.curvature_per_m - a.curvature_per_m),
        }
    }

    /// The world point at arc length `s` and lateral offset `lateral_m` (+left).
    pub fn point(&self, s: f64, lateral_m: f64) -> (f64, f64) {
        let c = self.at(s);
        (c.x_m - lateral_m * c.heading_rad.sin(), c.y_m + lateral_m * c.heading_rad.cos())
    }

    /// Projects a world point onto the centre, searching near `hint` (a sample index) first.
    pub fn project(&self, x: f64, y: f64, hint: Option<usize>) -> Projection {
        let n = self.samples.len();
        let (lo, hi) = match hint {
            Some(h) => (h.saturating_sub(40), (h + 400).min(n - 1)),
            None => (0, n - 1),
        };
        let mut best = (f64::INFINITY, lo, 0.0);
        for i in lo..hi.max(lo + 1).min(n - 1) {
            let (a, b) = (&self.samples[i], &self.samples[i + 1]);
            let (dx, dy) = (b.x_m - a.x_m, b.y_m - a.y_m);
            let len2 = dx * dx + dy * dy;
            let t = if len2 > 0.0 { (((x - a.x_m) * dx + (y - a.y_m) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let (px, py) = (a.x_m + t * dx, a.y_m + t * dy);
            let d2 = (x - px).powi(2) + (y - py).powi(2);
            if d2 < best.0 {
                best = (d2, i, t);
            }
        }
        let (d2, i, t) = best;
        let c = self.at(self.samples[i].s_m + t * DS_M);
        let lateral = -(x - c.x_m) * c.heading_rad.sin() + (y - c.y_m) * c.heading_rad.cos();
        Projection {
            s_m: c.s_m,
            lateral_m: lateral,
            heading_rad: c.heading_rad,
            curvature_per_m: c.curvature_per_m,
            index: i,
            distance_m: d2.sqrt(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curve_integrates_to_a_circle() {
        let r = 800.0;
        let road = Road::from_curvature("arc", 400.0, 3.6, |_| 1.0 / r);
        let end = road.at(400.0);
        // A circle of radius r centred at (0, r): chord geometry.
        let expect_x = r * (400.0 / r).sin();
        let expect_y = r * (1.0 - (400.0 / r).cos());
        assert!((end.x_m - expect_x).abs() < 1e-6 && (end.y_m - expect_y).abs() < 1e-6, "{end:?}");
        assert!((end.heading_rad - 0.5).abs() < 1e-9);
    }

    #[test]
    fn projection_recovers_offsets() {
        let road = Road::curved(600.0, 3.6, 50.0, 40.0, 1.0 / 700.0);
        for (s, lat) in [(10.0, 0.3), (120.0, -1.2), (400.0, 0.0), (500.0, 1.7)] {
            let (x, y) = road.point(s, lat);
            let p = road.project(x, y, None);
            assert!((p.s_m - s).abs() < 1e-3 && (p.lateral_m - lat).abs() < 1e-3, "{s} {lat}: {p:?}");
            let hinted = road.project(x, y, Some(p.index));
            assert_eq!(hinted.index, p.index);
        }
    }

    #[test]
    fn trace_road_follows_the_trace_and_extends() {
        let pts: Vec<(f64, f64)> =
            (0..300).map(|i| (i as f64 * 2.0, 0.001 * (i as f64 * 2.0).powi(2) / 10.0)).collect();
        let road = Road::from_trace("trace", &pts, 3.6, 5.0, 100.0).expect("road");
        assert!(road.length_m() > 598.0 + 99.0);
        let p = road.project(300.0, 0.001 * 300.0f64.powi(2) / 10.0, None);
        assert!(p.lateral_m.abs() < 0.01, "{p:?}");
        // y = x²/10000: curvature ≈ 2e-4 near the start.
        assert!((road.at(20.0).curvature_per_m - 2e-4).abs() < 2e-5, "{}", road.at(20.0).curvature_per_m);
        assert!(Road::from_trace("x", &[(0.0, 0.0), (1.0, 0.0)], 3.6, 1.0, 0.0).is_none());
    }
}
