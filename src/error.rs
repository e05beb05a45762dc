//! The one error type of the core. The Python binding maps [`Error::InvalidArgument`] and
//! [`Error::NotConverged`] to `ValueError`, and hands a [`Error::Callback`] back unchanged.

use std::fmt;

/// Everything the core can refuse or fail at. No function of the core panics on user input.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An argument is out of its domain: `field` names it, `got` shows it, `expected` says what is valid.
    #[error("{field}: got {got}, expected {expected}")]
    InvalidArgument {
        field: String,
        got: String,
        expected: String,
    },
    /// An iteration (the model inverse, the least-squares polish) did not converge.
    #[error("{0}")]
    NotConverged(String),
    /// An error raised by user code (a Python objective or callback, a Ctrl-C); carried through
    /// the core untouched so the binding can re-raise the original.
    #[error("{0}")]
    Callback(Box<dyn std::error::Error + Send + Sync>),
}

/// Result alias of the core.
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// Shorthand for [`Error::InvalidArgument`].
    pub fn invalid(
        field: impl Into<String>,
        got: impl fmt::Display,
        expected: impl Into<String>,
    ) -> Self {
        Error::InvalidArgument {
            field: field.into(),
            got: got.to_string(),
            expected: expected.into(),
        }
    }
}

/// Checks that every value of `values` is finite, naming the first one that is not.
pub fn ensure_finite(field: &str, values: &[f64]) -> Result<()> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(Error::invalid(
            format!("{field}[{i}]"),
            values[i],
            "a finite number",
        )),
    }
}
