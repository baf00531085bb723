//! Ingest throughput on a generated ~1 GB MCAP with camera and perception channels.
//!
//! `cargo bench -p alc_ingest --bench ingest` (size: `ALC_BENCH_GB`, default 1.0; files are
//! kept in `$CARGO_TARGET_DIR/bench-data` and reused). For two layouts (zstd chunks, as
//! Foxglove tools write; uncompressed chunks, as rosbag2's mcap storage writes by default) it
//! times: a read of every channel with the perception decoded, and a read of perception and
//! vehicle state only, which skips the camera channel through the summary index.

#[path = "synth.rs"]
mod synth;

use alc_core::{Diagnostics, StreamKind};
use alc_ingest::{Log, StreamOptions, read_streams};
use std::ops::ControlFlow;
use std::path::PathBuf;
use std::time::Instant;
use synth::{SynthOptions, write_synthetic};

const IMAGE_BYTES: usize = 200_000;

fn data_dir() -> PathBuf {
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target"));
    let dir = target.join("bench-data");
    std::fs::create_dir_all(&dir).expect("bench dir");
    dir
}

fn run(path: &std::path::Path, streams: &[StreamKind]) -> (f64, u64, alc_ingest::Integrity) {
    let start = Instant::now();
    let mut log = Log::open(path, &alc_core::Limits::DEFAULT).expect("open");
    let mut diags = Diagnostics::default();
    let opts = StreamOptions { streams: streams.iter().copied().collect(), ..Default::default() };
    let mut frames = 0u64;
    let summary = read_streams(&mut log, &opts, &mut diags, |ev| {
        frames += u64::from(ev.kind == StreamKind::Perception);
        ControlFlow::Continue(())
    })
    .expect("reads");
    assert!(!diags.has_damage(), "{:?}", diags.entries());
    (start.elapsed().as_secs_f64(), frames, summary.read.integrity)
}

fn main() {
    let gb: f64 = std::env::var("ALC_BENCH_GB").ok().and_then(|v| v.parse().ok()).unwrap_or(1.0);
    let per_frame = IMAGE_BYTES + 14_000 + 250;
    let frames = ((gb * 1e9) / per_frame as f64) as u64;
    println!(
        "ingest benchmark: {frames} frames at 20 Hz ({:.0} s of driving): JSON perception (192 points x 3 lines), vehicle state, CDR camera frames of {} kB",
        frames as f64 / 20.0,
        IMAGE_BYTES / 1000
    );
    for (label, compression) in [("zstd chunks", Some(mcap::Compression::Zstd)), ("uncompressed chunks", None)] {
        let name = format!("ingest-{gb}gb-{}.mcap", if compression.is_some() { "zstd" } else { "none" });
        let path = data_dir().join(name);
        if !path.exists() {
            let t = Instant::now();
            write_synthetic(
                &path,
                SynthOptions {
                    frames,
                    image_bytes: IMAGE_BYTES,
                    compression,
                    separate_image_chunks: false,
                    chunk_size: 4 << 20,
                },
            );
            println!("  (generated {} in {:.1} s)", path.display(), t.elapsed().as_secs_f64());
        }
        let size = std::fs::metadata(&path).expect("size").len() as f64;
        println!("{label}: {:.2} GB", size / 1e9);
        let (t_all, f_all, _) = run(&path, &StreamKind::ALL);
        println!(
            "  every channel read, perception decoded : {t_all:6.2} s  {:8.0} perception frames/s  {:6.0} MB/s",
            f_all as f64 / t_all,
            size / 1e6 / t_all
        );
        let (t_sel, f_sel, i) = run(&path, &[StreamKind::Perception, StreamKind::VehicleState]);
        assert_eq!(f_sel, f_all);
        println!(
            "  camera skipped through the index        : {t_sel:6.2} s  {:8.0} perception frames/s  ({:.2} GB not read; {} of {} chunks via the message index, {} skipped whole)",
            f_sel as f64 / t_sel,
            i.bytes_skipped_by_index as f64 / 1e9,
            i.chunks_read_via_message_index,
            i.chunks,
            i.chunks_skipped_by_index
        );
    }
}
