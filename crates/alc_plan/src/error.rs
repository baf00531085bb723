//! Why a planner cannot plan a frame: its lines cannot be fitted.

/// Why a fit is impossible.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("{0} points are too few for a cubic fit (need 4)")]
    TooFewPoints(usize),
    #[error("x, y and std have {x}, {y} and {std} points")]
    LengthMismatch { x: usize, y: usize, std: usize },
    #[error("point {0} is not finite or its std is not positive")]
    BadPoint(usize),
    #[error("the normal equations are singular")]
    Singular,
    /// The L1 bound fit's linear programme did not solve (clarabel's status).
    #[error("the L1 bound fit did not solve (clarabel: {status:?})")]
    Solver { status: clarabel::solver::SolverStatus },
    /// clarabel refused to set the programme up.
    #[error("the L1 bound fit could not be set up")]
    SolverSetup,
}
