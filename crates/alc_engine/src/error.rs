//! The engine's one error: a pipeline name that is not in the registry. (A closed loop itself
//! never fails: a frame that cannot be planned or a solve that fails is a step's status.)

use crate::pipeline::Pipeline;

/// A name that is not in the registry.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown pipeline `{name}` (known: {known})", known = Pipeline::known_names())]
pub struct UnknownPipeline {
    pub name: String,
}
