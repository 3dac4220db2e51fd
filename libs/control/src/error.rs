//! The one error type of the control crate.
//!
//! Only functions whose input can be bad (non-finite numbers, degenerate fingertip
//! geometry, invalid configuration) return it; pure math functions are infallible.

/// Errors of the control laws (non-finite input, degenerate geometry, bad configuration).
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ControlError {
    /// An input contained NaN or Inf.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// which input
        what: &'static str,
    },
    /// Fewer grasping fingertips than a pose estimate needs (at least 3).
    #[error("{got} fingertips given, the object pose needs at least 3")]
    TooFewFingertips {
        /// number of fingertips given
        got: usize,
    },
    /// Three fingertips (or the whole set) are (nearly) collinear, so the object
    /// orientation cannot be recovered (4.14), (4.21).
    #[error(
        "fingertips {first}, {second}, {third} of the {frame} set are collinear (|v1 x v2| = {cross_norm:e} m^2)"
    )]
    DegenerateFingertips {
        /// "object" (the constant sigma_i of the grasp) or "measured" (palm-frame tips)
        frame: &'static str,
        /// index of the first fingertip of the triple
        first: usize,
        /// index of the second fingertip of the triple
        second: usize,
        /// index of the third fingertip of the triple
        third: usize,
        /// norm of the cross product of the two triangle edges, m^2
        cross_norm: f64,
    },
    /// A configuration value is outside its valid range.
    #[error("invalid configuration {field}: {reason}")]
    InvalidConfig {
        /// the offending field, as named in the TOML
        field: &'static str,
        /// what is wrong with it
        reason: &'static str,
    },
    /// The singular value decomposition did not converge (only with non-finite or absurd input).
    #[error("SVD of the {what} did not converge")]
    SvdNoConvergence {
        /// which matrix
        what: &'static str,
    },
    /// A matrix the law must invert is not positive definite (rank-deficient Jacobian,
    /// non-physical inertia, or non-finite input).
    #[error("{what} is singular or not positive definite")]
    Singular {
        /// which matrix
        what: &'static str,
    },
    /// A pose's rotation quaternion is not of unit norm (corrupt or mis-scaled input).
    #[error("rotation of {what} is not a unit quaternion (norm {norm})")]
    NotUnitQuaternion {
        /// which pose
        what: &'static str,
        /// its norm
        norm: f64,
    },
}
