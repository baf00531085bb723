//! Errors of the simulator: a setting it cannot drive, scenario data it cannot read, a frame it
//! cannot perceive or encode, a log it cannot write. Sources are chained.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("invalid simulation setting `{setting}`: {why}")]
    Config { setting: &'static str, why: String },
    #[error("cannot read scenario data `{}`", path.display())]
    DataIo {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("scenario data `{}`: {why}", path.display())]
    Data { path: PathBuf, why: String },
    #[error("patch texture `{}`: {why}", path.display())]
    Texture { path: PathBuf, why: String },
    /// The lane network cannot be used (the runtime, the model file or its contract).
    #[error(transparent)]
    Model(alc_perceive::PerceiveError),
    #[error("neural perception failed at frame {frame} ({t_s:.2} s)")]
    Perception {
        frame: u64,
        t_s: f64,
        #[source]
        source: alc_perceive::PerceiveError,
    },
    #[error("cannot encode the camera frame of frame {frame} as JPEG")]
    Encode {
        frame: u64,
        #[source]
        source: jpeg_encoder::EncodingError,
    },
    #[error(transparent)]
    Write(#[from] alc_ingest::IngestError),
}
