//! The one error type of the core. Every fallible kernel returns [`Result`]; the binding maps each variant
//! onto a Python exception, so the messages are written for the person who called the Python API.

use thiserror::Error;

/// What went wrong, named after the argument at fault.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum Error {
    /// A scalar argument is out of its domain (eps ≤ 0, min_samples < 1, ...).
    #[error("{name}: {reason}")]
    InvalidArgument { name: &'static str, reason: String },

    /// An array has the wrong size or shape for the call.
    #[error("{name}: expected {expected}, got {got}")]
    Shape { name: &'static str, expected: String, got: String },

    /// An array holds NaN or ±inf where only finite values make sense.
    #[error("{name}: contains a non-finite value (NaN or inf) at flat index {index}")]
    NonFinite { name: &'static str, index: usize },
}

impl Error {
    pub(crate) fn invalid(name: &'static str, reason: impl Into<String>) -> Self {
        Error::InvalidArgument { name, reason: reason.into() }
    }

    pub(crate) fn shape(name: &'static str, expected: impl Into<String>, got: impl Into<String>) -> Self {
        Error::Shape { name, expected: expected.into(), got: got.into() }
    }
}

pub type Result<T> = std::result::Result<T, Error>;

/// Checks that a buffer holds exactly `rows × cols` values.
pub(crate) fn check_len(name: &'static str, len: usize, rows: usize, cols: usize) -> Result<()> {
    match rows.checked_mul(cols) {
        Some(n) if n == len => Ok(()),
        _ => Err(Error::shape(name, format!("{rows}×{cols} = {} values", rows.saturating_mul(cols)), format!("{len} values"))),
    }
}
