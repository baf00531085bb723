//! The pinhole camera over a flat road: the one camera model of the toolkit, used by the
//! renderer (which pixel sees which road point), the road-plane warp of a logged frame to a
//! replayed viewpoint, and neural re-perception.
//!
//! Frames: the camera frame's origin is the optical centre, `height_m` above the road, mounted
//! `left_of_centre_m` to the left of the car's centre line and looking along the car's x axis,
//! pitched down by `pitch_rad`. Road points are given in the camera's ego frame (x forward,
//! y left, on the road plane below the optical centre), in m; pixels `(u, v)` are continuous
//! image coordinates (pixel centres at +0.5), u to the right, v down.

use alc_core::{CameraInfo, Header, Pose2, TimeNs};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// Intrinsics and mounting of a camera over the road plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Camera {
    pub width_px: u32,
    pub height_px: u32,
    /// Focal length, px.
    pub focal_px: f64,
    /// Principal point, px.
    pub cx_px: f64,
    pub cy_px: f64,
    /// Height of the optical centre above the road, m.
    pub height_m: f64,
    /// Downward pitch of the optical axis, rad.
    pub pitch_rad: f64,
    /// Lateral mounting offset to the left of the car's centre line, m.
    pub left_of_centre_m: f64,
}

/// Where OpenPilot v0.6.6 assumes its camera sits: `CAMERA_OFFSET` (+0.06 m) is added to the
/// lane lines to refer them to the car's centre line.
pub const OPENPILOT_CAMERA_LEFT_M: f64 = 0.06;

impl Default for Camera {
    /// 160×80, 50° horizontal field of view, the horizon a quarter of the way down the image,
    /// mounted 1.22 m up, level, 0.06 m left of the centre line (OpenPilot's camera offset).
    fn default() -> Self {
        Camera {
            width_px: 160,
            height_px: 80,
            focal_px: 80.0 / (25.0f64).to_radians().tan(),
            cx_px: 80.0,
            cy_px: 20.0,
            height_m: 1.22,
            pitch_rad: 0.0,
            left_of_centre_m: OPENPILOT_CAMERA_LEFT_M,
        }
    }
}

impl Camera {
    /// The camera of a `CameraInfo` (intrinsics and size from it; mounting from `mount`, since
    /// `CameraInfo` carries no extrinsics).
    pub fn from_info(info: &CameraInfo, mount: &Camera) -> Camera {
        Camera {
            width_px: info.width_px,
            height_px: info.height_px,
            focal_px: info.k[0],
            cx_px: info.k[2],
            cy_px: info.k[5],
            ..*mount
        }
    }

    /// The `sensor_msgs/CameraInfo` of the camera.
    pub fn info(&self, stamp: TimeNs) -> CameraInfo {
        CameraInfo {
            header: Header { stamp, frame_id: "camera_front".into() },
            width_px: self.width_px,
            height_px: self.height_px,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: [self.focal_px, 0.0, self.cx_px, 0.0, self.focal_px, self.cy_px, 0.0, 0.0, 1.0],
        }
    }

    /// Where the ray through pixel `(u, v)` meets the road, in the camera's ego frame, or `None`
    /// above the horizon or beyond `max_m` ahead.
    pub fn ground_point(&self, u: f64, v: f64, max_m: f64) -> Option<(f64, f64)> {
        let (xc, yc) = ((u - self.cx_px) / self.focal_px, (v - self.cy_px) / self.focal_px);
        let (s, c) = self.pitch_rad.sin_cos();
        let forward = c - yc * s;
        let down = yc * c + s;
        if down <= 1e-6 {
            return None;
        }
        let t = self.height_m / down;
        let x = t * forward;
        (x > 0.0 && x < max_m).then_some((x, -t * xc))
    }

    /// The pixel `(u, v)` of a road point in the camera's ego frame, if in front of the camera.
    pub fn project(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        let (s, c) = self.pitch_rad.sin_cos();
        // Camera axes for a road point (z = −height): right = −y, down, forward.
        let (right, down, forward) = (-y, self.height_m * c - x * s, x * c + self.height_m * s);
        (forward > 1e-6)
            .then(|| (self.cx_px + self.focal_px * right / forward, self.cy_px + self.focal_px * down / forward))
    }

    /// The camera's world pose (its ego-frame origin) for the car at world pose `car`.
    pub fn pose_in_world(&self, car: &Pose2) -> Pose2 {
        let (x, y) = car.world_from_ego(0.0, self.left_of_centre_m);
        Pose2::new(x, y, car.yaw_rad)
    }

    /// How the camera moved between the car poses `from` and `to`: the camera at `to`
    /// expressed in the camera frame at `from` (forward, left, yaw), what the road-plane warp
    /// of a frame taken at `from` needs to show it from `to`.
    pub fn displacement(&self, from: &Pose2, to: &Pose2) -> Pose2 {
        self.pose_in_world(from).relative(&self.pose_in_world(to))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ground_points_and_projection_are_inverse() {
        for pitch in [0.0, 0.03] {
            let cam = Camera { pitch_rad: pitch, ..Camera::default() };
            for (u, v) in [(80.0, 40.0), (10.0, 70.0), (150.0, 25.0)] {
                let (x, y) = cam.ground_point(u, v, 1e4).expect("below the horizon");
                let (u2, v2) = cam.project(x, y).expect("in front");
                assert!((u - u2).abs() < 1e-9 && (v - v2).abs() < 1e-9, "pitch {pitch}: ({u}, {v}) → ({u2}, {v2})");
            }
        }
        let cam = Camera::default();
        assert!(cam.ground_point(80.0, 19.0, 1e4).is_none(), "above the horizon");
        // Row 40 looks at h·f/(40 − 20) m.
        let (x, _) = cam.ground_point(80.0, 40.0, 1e4).expect("ground");
        assert!((x - 1.22 * cam.focal_px / 20.0).abs() < 1e-9);
        assert!(cam.ground_point(80.0, 40.0, 5.0).is_none(), "beyond the range");
    }

    #[test]
    fn the_camera_sits_left_of_the_car_and_moves_with_it() {
        let cam = Camera::default();
        let car = Pose2::new(10.0, 2.0, std::f64::consts::FRAC_PI_2);
        let p = cam.pose_in_world(&car);
        // Heading north (+y): left is −x.
        assert!((p.x_m - (10.0 - 0.06)).abs() < 1e-12 && (p.y_m - 2.0).abs() < 1e-12);
        // A car moved 0.5 m to its left and turned 0.01 rad: so did the camera, in its own frame.
        let from = Pose2::new(0.0, 0.0, 0.0);
        let to = Pose2::new(0.0, 0.5, 0.01);
        let d = cam.displacement(&from, &to);
        assert!((d.yaw_rad - 0.01).abs() < 1e-12);
        assert!((d.y_m - (0.5 + 0.06 * (0.01f64.cos() - 1.0))).abs() < 1e-12, "{d:?}");
        assert!((d.x_m + 0.06 * 0.01f64.sin()).abs() < 1e-12, "{d:?}");
    }

    #[test]
    fn camera_info_round_trips_the_intrinsics() {
        let cam = Camera { height_m: 1.4, pitch_rad: 0.02, ..Camera::default() };
        let info = cam.info(TimeNs(5));
        let back = Camera::from_info(&info, &cam);
        assert_eq!(back, cam);
    }
}
