//! The comma2k19 highway segment as a scenario: the recorded ECEF trace turned into a planar
//! road (ENU around frame 0, rotated so frame 1 lies on +x), and the CAN speed as the speed
//! profile. The human drove near the lane centre, so the trace is taken as the centre line.

use crate::error::SimError;
use alc_world::Road;
use std::path::Path;

/// A recorded trace ready to drive.
#[derive(Debug, Clone)]
pub struct RecordedTrace {
    pub road: Road,
    /// Seconds from the first camera frame, and the CAN speed then (m/s).
    pub speed_t_s: Vec<f64>,
    pub speed_mps: Vec<f64>,
    /// Length of the recording, s.
    pub duration_s: f64,
    /// Latitude/longitude of the ENU origin, degrees.
    pub origin_lat_lon_deg: (f64, f64),
}

impl RecordedTrace {
    /// The recorded speed at `t_s` after the start (linear interpolation, clamped).
    pub fn speed_at(&self, t_s: f64) -> f64 {
        alc_core::interp(t_s, &self.speed_t_s, &self.speed_mps)
    }
}

/// Reads a little-endian f8 NumPy array (`.npy`, no extension needed): its shape and values.
pub fn read_npy_f8(path: &Path) -> Result<(Vec<usize>, Vec<f64>), SimError> {
    let err = |why: String| SimError::Data { path: path.to_owned(), why };
    let bytes = std::fs::read(path).map_err(|source| SimError::DataIo { path: path.to_owned(), source })?;
    if bytes.len() < 10 || &bytes[..6] != b"\x93NUMPY" {
        return Err(err("not a NumPy .npy file".into()));
    }
    let (header_len, start) = match bytes[6] {
        1 => (usize::from(u16::from_le_bytes([bytes[8], bytes[9]])), 10),
        2 | 3 if bytes.len() >= 12 => (u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize, 12),
        v => return Err(err(format!("unsupported .npy version {v}"))),
    };
    let header = bytes.get(start..start + header_len).ok_or_else(|| err("header cut off".into()))?;
    let header = String::from_utf8_lossy(header);
    if !header.contains("'descr': '<f8'") {
        return Err(err(format!("expected little-endian f8 data, header is {header}")));
    }
    if header.contains("'fortran_order': True") {
        return Err(err("Fortran-ordered arrays are not supported".into()));
    }
    let shape_text = header
        .split("'shape': (")
        .nth(1)
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| err("no shape in header".into()))?;
    let shape: Vec<usize> = shape_text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(str::parse)
        .collect::<Result<_, _>>()
        .map_err(|_| err(format!("bad shape `{shape_text}`")))?;
    let count: usize = shape.iter().product();
    let data = &bytes[start + header_len..];
    if data.len() != count * 8 {
        return Err(err(format!("{} data bytes for shape {shape:?}", data.len())));
    }
    let values = data.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes"))).collect();
    Ok((shape, values))
}

/// ECEF → geodetic latitude/longitude (WGS84), radians.
fn ecef_to_lat_lon(x: f64, y: f64, z: f64) -> (f64, f64) {
    const A: f64 = 6_378_137.0;
    const E2: f64 = 6.694_379_990_14e-3;
    let lon = y.atan2(x);
    let p = x.hypot(y);
    let mut lat = z.atan2(p * (1.0 - E2));
    for _ in 0..6 {
        let n = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
        lat = (z + E2 * n * lat.sin()).atan2(p);
    }
    (lat, lon)
}

/// Loads `dir` (a comma2k19 segment: `global_pose/frame_{times,positions}`,
/// `processed_log/CAN/speed/{t,value}`).
pub fn load(dir: &Path, lane_width_m: f64) -> Result<RecordedTrace, SimError> {
    let (tshape, times) = read_npy_f8(&dir.join("global_pose/frame_times"))?;
    let (pshape, pos) = read_npy_f8(&dir.join("global_pose/frame_positions"))?;
    let pos_path = dir.join("global_pose/frame_positions");
    if pshape.len() != 2 || pshape[1] != 3 || tshape.first() != pshape.first() || pshape[0] < 3 {
        return Err(SimError::Data {
            path: pos_path,
            why: format!("positions {pshape:?} do not match times {tshape:?}"),
        });
    }
    let n = pshape[0];
    let p = |i: usize| (pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]);
    let (x0, y0, z0) = p(0);
    let (lat, lon) = ecef_to_lat_lon(x0, y0, z0);
    let enu = |i: usize| {
        let (x, y, z) = p(i);
        let (dx, dy, dz) = (x - x0, y - y0, z - z0);
        let e = -lon.sin() * dx + lon.cos() * dy;
        let nn = -lat.sin() * lon.cos() * dx - lat.sin() * lon.sin() * dy + lat.cos() * dz;
        (e, nn)
    };
    let (e1, n1) = enu(1);
    let theta = n1.atan2(e1);
    let (c, s) = (theta.cos(), theta.sin());
    let planar: Vec<(f64, f64)> = (0..n)
        .map(|i| {
            let (e, nn) = enu(i);
            (c * e + s * nn, -s * e + c * nn)
        })
        .collect();
    let road = Road::from_trace("comma2k19", &planar, lane_width_m, 5.0, 400.0)
        .ok_or_else(|| SimError::Data { path: pos_path.clone(), why: "trace too short".into() })?;
    let (_, st) = read_npy_f8(&dir.join("processed_log/CAN/speed/t"))?;
    let (_, sv) = read_npy_f8(&dir.join("processed_log/CAN/speed/value"))?;
    if st.len() != sv.len() || st.len() < 2 {
        return Err(SimError::Data {
            path: dir.join("processed_log/CAN/speed"),
            why: format!("{} times for {} speeds", st.len(), sv.len()),
        });
    }
    let t0 = times[0];
    Ok(RecordedTrace {
        road,
        speed_t_s: st.iter().map(|t| t - t0).collect(),
        speed_mps: sv,
        duration_s: times[n - 1] - t0,
        origin_lat_lon_deg: (lat.to_degrees(), lon.to_degrees()),
    })
}
