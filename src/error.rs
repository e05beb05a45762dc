//! The one error type of the core. The Python binding maps [`Error::InvalidArgument`] and
//! [`Error::NotConverged`] to `ValueError`, and hands a [`Error::Callback`] back unchanged.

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
    pub fn invalid(field: impl Into<String>, got: impl Shown, expected: impl Into<String>) -> Self {
        Error::InvalidArgument {
            field: field.into(),
            got: got.shown(),
            expected: expected.into(),
        }
    }
}

/// How a value appears in an error message.
pub trait Shown {
    fn shown(&self) -> String;
}

impl Shown for f64 {
    /// Plain for ordinary magnitudes, scientific otherwise: 1e300 is "1e300", not 301 digits.
    fn shown(&self) -> String {
        let v = *self;
        if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&v.abs()) {
            v.to_string()
        } else {
            format!("{v:e}")
        }
    }
}

macro_rules! shown_by_display {
    ($($t:ty),*) => {$(
        impl Shown for $t {
            fn shown(&self) -> String {
                self.to_string()
            }
        }
    )*};
}
shown_by_display!(usize, u64, i32, i64, &str, String);

/// Checks that every value of `values` is finite, naming the first one that is not.
#[inline]
pub fn ensure_finite(field: &str, values: &[f64]) -> Result<()> {
    // The common case first: one pass with no index bookkeeping.
    if values.iter().all(|v| v.is_finite()) {
        return Ok(());
    }
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(Error::invalid(
            format!("{field}[{i}]"),
            values[i],
            "a finite number",
        )),
    }
}
