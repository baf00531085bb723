//! Why a patch cannot be optimised.

#[derive(Debug, thiserror::Error)]
pub enum AttackError {
    #[error("invalid optimisation setting `{setting}`: {why}")]
    Setting { setting: &'static str, why: String },
    #[error(transparent)]
    Model(#[from] alc_perceive::PerceiveError),
    #[error(transparent)]
    Sim(#[from] alc_sim::SimError),
    #[error("cannot read `{}`", path.display())]
    Read {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot write `{}`", path.display())]
    Write {
        path: std::path::PathBuf,
        #[source]
        source: std::io::Error,
    },
}
