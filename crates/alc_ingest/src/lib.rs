//! Log ingest for alc-forensics: MCAP, ROS 1 bags and ROS 2 bags in, typed canonical ALC
//! streams out. This is the only crate that knows container formats and wire encodings.
//!
//! Layers, bottom up: container readers ([`Log`], push-style, bounded memory, integrity facts),
//! schema-driven decoders (`json`, `cdr` from the `ros2msg` text in the file, `ros1` from the
//! bag's connection definition) into a dynamic [`Value`], the canonical profile mapping values
//! onto [`alc_core`] records ([`TopicMap`], [`map_record`]), and two consumers: [`inspect`] (read
//! everything, summarise) and [`read_streams`] (typed events in log-time order). Damage never
//! aborts a read: it is counted in [`alc_core::Diagnostics`].
//!
//! ```no_run
//! use alc_ingest::{read_streams, Log, StreamOptions};
//! use alc_core::{Diagnostics, StreamRecord};
//! use std::ops::ControlFlow;
//!
//! let mut log = Log::open("drive.mcap".as_ref(), &alc_core::Limits::DEFAULT)?;
//! let mut diags = Diagnostics::default();
//! let mut frames = 0;
//! read_streams(&mut log, &StreamOptions::default(), &mut diags, |ev| {
//!     if let StreamRecord::Perception(_) = ev.record {
//!         frames += 1;
//!     }
//!     ControlFlow::Continue(())
//! })?;
//! # Ok::<(), alc_ingest::IngestError>(())
//! ```

mod catalog;
pub mod cereal;
mod channels;
mod decode;
pub mod encode;
mod error;
mod file_profile;
pub mod format;
mod inspect;
pub mod jsonschema;
mod log;
mod mcap_source;
pub mod msgdef;
pub mod openpilot;
mod profile;
pub mod profiles;
mod rlog_source;
pub use rlog_source::{FORMAT_NAME as OPENPILOT_RLOG_FORMAT, is_route as is_openpilot_route};
mod ros1_source;
mod ros2_source;
mod source;
mod streams;
mod value;
pub mod wire;
mod writer;

pub use catalog::{ROS2_MESSAGES, ros2_message_text, ros2msg_definition};
pub use decode::{ChannelDecoder, DecodeError, DecodeOutcome};
pub use error::{ConfigError, IngestError, ReadError};
pub use file_profile::FileProfile;
pub use inspect::{InspectReport, StreamInfo, TopicSummary, inspect};
pub use log::{Log, input_files};
pub use mcap::records as mcap_records;
pub use mcap_source::walk_mcap_records;
pub use openpilot::LogProfile;
pub use profile::{MapError, MatchedBy, TopicMap, accepts, map_record};
pub use profiles::ProfileChoice;
pub use source::{
    ChannelInfo, CrcStatus, Integrity, LogFormat, MetadataRecord, RawMessage, ReadContext, Selection, SourceEvent,
};
pub use streams::{StreamAssignment, StreamEvent, StreamOptions, StreamSummary, read_streams};
pub use value::{Name, Value};
pub use writer::{LogWriter, RawWriter, WireEncoding};
