//! Why neural perception cannot run, or cannot perceive a frame.

use std::path::PathBuf;
use std::sync::Arc;

/// A neural perception error; sources are chained (print with `{:#}` or walk `source()`).
#[derive(Debug, thiserror::Error)]
pub enum PerceiveError {
    /// A frame whose header claims more than the resource limits allow (not decoded).
    #[error("{format} frame: {why}")]
    TooLarge { format: &'static str, why: String },
    /// The ONNX Runtime library is not installed where it is looked for.
    #[error(
        "the ONNX Runtime library (libonnxruntime.so, version {version}) was not found: run `bash scripts/setup.sh` in the repository (it installs onnxruntime=={version} into .venv), or set ALC_ORT_DYLIB to the library's path"
    )]
    RuntimeNotFound { version: &'static str },
    #[error("${var} points to `{}`, which is not a file", path.display())]
    RuntimeNotAFile { var: &'static str, path: PathBuf },
    #[error("cannot load the ONNX Runtime library `{}` (found via {how})", path.display())]
    RuntimeLoad {
        path: PathBuf,
        how: &'static str,
        #[source]
        source: ort::LoadDynamicError,
    },
    #[error("cannot create the ONNX Runtime environment")]
    RuntimeEnvironment {
        #[source]
        source: ort::Error,
    },
    /// The runtime failed to start earlier in this process (the first failure, shared).
    #[error(transparent)]
    Runtime(Arc<PerceiveError>),
    #[error("cannot read the lane model `{}`", path.display())]
    ModelRead {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("ONNX Runtime cannot load the lane model `{}`", path.display())]
    ModelLoad {
        path: PathBuf,
        #[source]
        source: ort::Error,
    },
    /// The model does not follow the contract (inputs, outputs, metadata).
    #[error("the lane model `{}` does not fit: {why}", path.display())]
    ModelContract { path: PathBuf, why: String },
    #[error("lane model inference failed ({stage})")]
    Inference {
        stage: &'static str,
        #[source]
        source: ort::Error,
    },
    #[error("the lane model takes {want_width}×{want_height} frames; this one is {width}×{height}")]
    FrameSize { want_width: u32, want_height: u32, width: u32, height: u32 },
    #[error("a batch of {rows} rows has {values} values and {masks} mask sets")]
    Batch { rows: usize, values: usize, masks: usize },
    #[error("dropout rate {rate} is not in [0, 1)")]
    DropoutRate { rate: f64 },
    #[error("cannot decode the {format} frame")]
    Decode {
        format: &'static str,
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    #[error("{format} frame: {why}")]
    Unsupported { format: &'static str, why: String },
}
