//! Reading through the summary index skips the channels a read does not need: whole chunks
//! when they hold only such channels, and the bytes of those channels inside uncompressed
//! chunks (via the message index). The records delivered are the same as a full read's.

#[path = "../benches/synth.rs"]
mod synth;

use alc_core::{Diagnostics, StreamKind, StreamRecord};
use alc_ingest::{Log, StreamOptions, read_streams};
use std::ops::ControlFlow;
use synth::{SynthOptions, write_synthetic};

fn perception(path: &std::path::Path, streams: &[StreamKind]) -> (Vec<StreamRecord>, alc_ingest::StreamSummary) {
    let mut log = Log::open(path, &alc_core::Limits::DEFAULT).expect("open");
    let mut diags = Diagnostics::default();
    let opts = StreamOptions { streams: streams.iter().copied().collect(), ..Default::default() };
    let mut out = Vec::new();
    let summary = read_streams(&mut log, &opts, &mut diags, |ev| {
        if ev.kind == StreamKind::Perception {
            out.push(ev.record);
        }
        ControlFlow::Continue(())
    })
    .expect("reads");
    assert!(!diags.has_damage(), "{:?}", diags.entries());
    (out, summary)
}

#[test]
fn separate_image_chunks_are_not_read() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("sep.mcap");
    let opts = SynthOptions {
        frames: 40,
        image_bytes: 20_000,
        compression: Some(mcap::Compression::Zstd),
        separate_image_chunks: true,
        chunk_size: 256 * 1024,
    };
    let counts = write_synthetic(&path, opts);
    let (all, full) = perception(&path, &StreamKind::ALL);
    let (some, skipped) = perception(&path, &[StreamKind::Perception, StreamKind::VehicleState]);
    assert_eq!(all.len(), 40);
    assert_eq!(all, some);
    assert_eq!(full.read.integrity.chunks_skipped_by_index, 0);
    assert_eq!(skipped.read.integrity.chunks_skipped_by_index, 40, "one image chunk per frame skipped");
    assert!(skipped.read.integrity.bytes_skipped_by_index > 40 * 20_000 / 2);
    assert_eq!(skipped.read.skipped.get("/camera/front/image"), Some(&Some(counts["/camera/front/image"])));
}

#[test]
fn uncompressed_mixed_chunks_are_read_through_the_message_index() {
    let dir = tempfile::tempdir().expect("tmp");
    let path = dir.path().join("mixed.mcap");
    let opts = SynthOptions {
        frames: 30,
        image_bytes: 50_000,
        compression: None,
        separate_image_chunks: false,
        chunk_size: 400_000,
    };
    write_synthetic(&path, opts);
    let (all, _) = perception(&path, &StreamKind::ALL);
    let (some, skipped) = perception(&path, &[StreamKind::Perception]);
    assert_eq!(all.len(), 30);
    assert_eq!(all, some, "same records as a full read, in the same order");
    let i = &skipped.read.integrity;
    assert!(i.index_used);
    assert!(i.chunks_read_via_message_index > 0, "{i:?}");
    assert_eq!(i.chunks_read_via_message_index + i.chunks_skipped_by_index, i.chunks, "{i:?}");
    assert_eq!(i.chunk_crc_not_checked, i.chunks_read_via_message_index);
    assert!(i.bytes_skipped_by_index > 30 * 50_000, "image bytes stay on disk: {i:?}");
}
