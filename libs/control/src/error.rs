//! The one error type of the control crate.

/// Errors of the control laws (bad dimensions, non-finite input, degenerate geometry).
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ControlError {
    /// An input contained NaN or Inf.
    #[error("non-finite value in {what}")]
    NonFinite {
        /// which input
        what: &'static str,
    },
}
