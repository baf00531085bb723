//! A synthetic drive log writer for ingest tests and benchmarks: JSON perception frames
//! (192 points per line) and vehicle states at 20 Hz, plus camera frames of a chosen size.

use mcap::records::MessageHeader;
use mcap::{Compression, WriteOptions};
use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::Path;

/// How the synthetic log is laid out.
#[derive(Debug, Clone, Copy)]
pub struct SynthOptions {
    pub frames: u64,
    pub image_bytes: usize,
    pub compression: Option<Compression>,
    /// Put camera frames in chunks of their own (flush around them).
    pub separate_image_chunks: bool,
    pub chunk_size: u64,
}

pub const T0: u64 = 1_700_000_000_000_000_000;
pub const PERIOD_NS: u64 = 50_000_000;

fn perception_json(k: u64) -> Vec<u8> {
    let t = T0 + k * PERIOD_NS;
    let n = 192;
    let xs: Vec<f32> = (0..n).map(|i| i as f32).collect();
    let line = |off: f32| {
        serde_json::json!({
            "y": xs.iter().map(|x| off + 0.0005 * x * x * ((k % 7) as f32 - 3.0) * 0.01).collect::<Vec<f32>>(),
            "std": xs.iter().map(|x| 0.05 + 0.004 * x).collect::<Vec<f32>>(),
            "prob": 0.9,
            "model_std": xs.iter().map(|x| 0.01 + 0.002 * x).collect::<Vec<f32>>(),
        })
    };
    serde_json::to_vec(&serde_json::json!({
        "header": {"stamp": {"sec": t / 1_000_000_000, "nanosec": t % 1_000_000_000}, "frame_id": "camera"},
        "frame_id": k,
        "x": xs,
        "left": line(1.8),
        "right": line(-1.8),
        "path": line(0.0),
    }))
    .expect("serialises")
}

fn vehicle_json(k: u64) -> Vec<u8> {
    let t = T0 + k * PERIOD_NS;
    serde_json::to_vec(&serde_json::json!({
        "header": {"stamp": {"sec": t / 1_000_000_000, "nanosec": t % 1_000_000_000}, "frame_id": "base_link"},
        "speed_mps": 29.0, "accel_mps2": 0.0, "yaw_rate_rps": 0.0, "steering_wheel_angle_rad": 0.0, "alc_engaged": true
    }))
    .expect("serialises")
}

/// A `sensor_msgs/msg/CompressedImage` in little-endian CDR.
fn compressed_image_cdr(t: u64, payload: &[u8]) -> Vec<u8> {
    fn align(buf: &mut Vec<u8>, n: usize) {
        while !(buf.len() - 4).is_multiple_of(n) {
            buf.push(0);
        }
    }
    fn string(buf: &mut Vec<u8>, s: &str) {
        align(buf, 4);
        buf.extend((s.len() as u32 + 1).to_le_bytes());
        buf.extend(s.as_bytes());
        buf.push(0);
    }
    let mut buf = vec![0, 1, 0, 0];
    buf.extend(((t / 1_000_000_000) as i32).to_le_bytes());
    buf.extend(((t % 1_000_000_000) as u32).to_le_bytes());
    string(&mut buf, "camera");
    string(&mut buf, "jpeg");
    align(&mut buf, 4);
    buf.extend((payload.len() as u32).to_le_bytes());
    buf.extend(payload);
    buf
}

/// Writes the log; returns the number of messages per topic.
pub fn write_synthetic(path: &Path, o: SynthOptions) -> BTreeMap<&'static str, u64> {
    let file = BufWriter::with_capacity(1 << 20, std::fs::File::create(path).expect("create"));
    let mut w =
        WriteOptions::new().compression(o.compression).chunk_size(Some(o.chunk_size)).create(file).expect("writer");
    let meta = BTreeMap::new();
    let sp = w.add_schema("alc_msgs/msg/LanePerception", "jsonschema", b"{}").expect("schema");
    let sv = w.add_schema("alc_msgs/msg/VehicleState", "jsonschema", b"{}").expect("schema");
    let image_schema = alc_ingest::ros2msg_definition("sensor_msgs/msg/CompressedImage").expect("catalogue type");
    let si = w.add_schema("sensor_msgs/msg/CompressedImage", "ros2msg", image_schema.as_bytes()).expect("schema");
    let cp = w.add_channel(sp, "/alc/perception", "json", &meta).expect("channel");
    let cv = w.add_channel(sv, "/alc/vehicle_state", "json", &meta).expect("channel");
    let ci = w.add_channel(si, "/camera/front/image", "cdr", &meta).expect("channel");
    // Camera frames are incompressible noise, new for every frame, as JPEG data is.
    let mut image = vec![0u8; o.image_bytes];
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut counts = BTreeMap::new();
    for k in 0..o.frames {
        let t = T0 + k * PERIOD_NS;
        let h = |channel_id, dt| MessageHeader { channel_id, sequence: k as u32, log_time: t + dt, publish_time: t };
        if o.image_bytes > 0 {
            if o.separate_image_chunks {
                w.flush().expect("flush");
            }
            for chunk in image.chunks_mut(8) {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                let bytes = x.to_le_bytes();
                chunk.copy_from_slice(&bytes[..chunk.len()]);
            }
            w.write_to_known_channel(&h(ci, 1_000), &compressed_image_cdr(t, &image)).expect("write");
            if o.separate_image_chunks {
                w.flush().expect("flush");
            }
            *counts.entry("/camera/front/image").or_default() += 1;
        }
        w.write_to_known_channel(&h(cp, 2_000), &perception_json(k)).expect("write");
        w.write_to_known_channel(&h(cv, 3_000), &vehicle_json(k)).expect("write");
        *counts.entry("/alc/perception").or_default() += 1;
        *counts.entry("/alc/vehicle_state").or_default() += 1;
    }
    w.finish().expect("finish");
    counts
}
