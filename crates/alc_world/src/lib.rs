//! The world model of alc-forensics, below everything that uses it: road and lane-centre
//! geometry ([`Road`]), the one pinhole camera over the road plane ([`Camera`]: intrinsics,
//! mounting height, pitch, lateral offset; ground-plane ray casting and projection), and the
//! lane-departure criterion. The simulator renders and perceives with it, the forensic path
//! measures deviations and warps camera frames with it; neither depends on the other.
//!
//! Frames and units: a world frame (x, y in m, headings counter-clockwise from +x in rad);
//! ego frames x forward, y left (REP-103).
//!
//! ```
//! use alc_world::{Camera, Road};
//!
//! let road = Road::curved(600.0, 3.6, 100.0, 60.0, 1.0 / 2000.0);
//! let (x, y) = road.point(300.0, 0.5);
//! let p = road.project(x, y, None);
//! assert!((p.lateral_m - 0.5).abs() < 1e-3);
//!
//! let cam = Camera::default();
//! let (u, v) = cam.project(20.0, -1.8).expect("in front");
//! let (gx, gy) = cam.ground_point(u, v, 1e3).expect("on the road");
//! assert!((gx - 20.0).abs() < 1e-9 && (gy + 1.8).abs() < 1e-9);
//! ```

mod camera;
mod departure;
mod road;

pub use camera::{Camera, OPENPILOT_CAMERA_LEFT_M};
pub use departure::{HIGHWAY_LANE_WIDTH_M, departure_threshold_m};
pub use road::{DS_M, Projection, Road, RoadSample};
