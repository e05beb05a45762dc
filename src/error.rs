//! The one error type of the core. The Python binding maps each variant to one Python exception
//! (`src/python.rs`, `to_py`): [`Error::InvalidArgument`] to `InvalidArgumentError` (a
//! `ValueError` carrying `.field`), [`Error::NotConverged`] to `NotConvergedError`,
//! [`Error::Cancelled`] to `KeyboardInterrupt`, [`Error::ThreadPool`] to `WorkerError`,
//! [`Error::OutOfMemory`] to `MemoryError`, and hands a [`Error::Callback`] back unchanged.

use std::sync::atomic::{AtomicBool, Ordering};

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
    /// The run was cancelled (Ctrl-C in Python, or a caller's cancel flag) before it finished.
    #[error("cancelled")]
    Cancelled,
    /// The worker threads of a batch could not be started.
    #[error("could not start the worker threads: {0}")]
    ThreadPool(String),
    /// A buffer of the size the arguments ask for could not be allocated.
    #[error("{0}")]
    OutOfMemory(String),
    /// An error raised by user code (a Python objective or callback, a Ctrl-C); carried through
    /// the core untouched so the binding can re-raise the original.
    #[error("{0}")]
    Callback(Box<dyn std::error::Error + Send + Sync>),
}

/// The cancel flag of a run that nobody cancels.
/// The names of a choice as an error's "expected" says them: `"a", "b" or "c"`.
pub fn one_of(names: &[&str]) -> String {
    let quoted: Vec<String> = names.iter().map(|n| format!("{n:?}")).collect();
    match quoted.split_last() {
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
        None => String::new(),
    }
}

/// The variant of `all` whose `name` is `name`, or the error of `field` listing every name.
pub fn parse_choice<T: Copy>(
    field: &str,
    name: &str,
    all: &[T],
    name_of: fn(T) -> &'static str,
) -> Result<T> {
    all.iter()
        .copied()
        .find(|&v| name_of(v) == name)
        .ok_or_else(|| {
            let names: Vec<&str> = all.iter().map(|&v| name_of(v)).collect();
            Error::invalid(field, format!("{name:?}"), one_of(&names))
        })
}

pub fn never_cancelled() -> &'static AtomicBool {
    static NEVER: AtomicBool = AtomicBool::new(false);
    &NEVER
}

/// [`Error::Cancelled`] once `cancel` is set: what every long native loop calls every few
/// milliseconds' worth of work.
#[inline]
pub fn check_cancel(cancel: &AtomicBool) -> Result<()> {
    if cancel.load(Ordering::Relaxed) {
        Err(Error::Cancelled)
    } else {
        Ok(())
    }
}

/// A vector of `len` copies of `value`, or [`Error::OutOfMemory`] naming `what` when it cannot
/// be allocated (instead of the abort of `vec!`).
pub fn try_filled<T: Clone>(len: usize, value: T, what: &str) -> Result<Vec<T>> {
    let mut v = Vec::new();
    try_grow(&mut v, len, value, what)?;
    Ok(v)
}

/// An empty vector with room for `len` values, allocated fallibly and not written: the pages
/// are touched as the values are pushed, inside the caller's loop that polls its cancel flag.
pub fn try_with_capacity<T>(len: usize, what: &str) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| {
        Error::OutOfMemory(format!(
            "{what}: could not allocate {len} values of {} bytes",
            std::mem::size_of::<T>()
        ))
    })?;
    Ok(v)
}

/// Resizes `v` to `len` copies of `value` (truncating or filling), the growth allocated
/// fallibly: [`Error::OutOfMemory`] naming `what` instead of an abort.
pub fn try_grow<T: Clone>(v: &mut Vec<T>, len: usize, value: T, what: &str) -> Result<()> {
    if len > v.len() {
        v.try_reserve_exact(len - v.len()).map_err(|_| {
            Error::OutOfMemory(format!(
                "{what}: could not allocate {len} values of {} bytes",
                std::mem::size_of::<T>()
            ))
        })?;
    }
    v.resize(len, value);
    Ok(())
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

impl Error {
    /// The argument an [`Error::InvalidArgument`] names (`None` for the other variants).
    pub fn field(&self) -> Option<&str> {
        match self {
            Error::InvalidArgument { field, .. } => Some(field),
            _ => None,
        }
    }
}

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

/// `text` when it has at most `limit` characters, otherwise its first `limit - 3` characters
/// and "...": cut on a character boundary, since user text (a repr) is any unicode.
pub fn shorten(text: &str, limit: usize) -> String {
    if text.chars().count() > limit {
        let cut: String = text.chars().take(limit.saturating_sub(3)).collect();
        format!("{cut}...")
    } else {
        text.to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn an_allocation_too_large_is_an_error_not_an_abort() {
        let err = try_filled(usize::MAX / 8, 0.0f64, "the test's buffer").unwrap_err();
        assert!(matches!(err, Error::OutOfMemory(ref m) if m.contains("the test's buffer")));
        assert!(try_with_capacity::<f64>(usize::MAX / 8, "w").is_err());
        assert!(try_with_capacity::<f64>(10, "w").unwrap().capacity() >= 10);
        let mut v = vec![1.0f64; 3];
        assert!(try_grow(&mut v, usize::MAX / 16, 0.0, "v").is_err());
        try_grow(&mut v, 1, 0.0, "v").unwrap();
        assert_eq!(v, [1.0]);
    }

    #[test]
    fn a_set_flag_cancels() {
        let flag = AtomicBool::new(false);
        assert!(check_cancel(&flag).is_ok());
        flag.store(true, Ordering::Relaxed);
        assert!(matches!(check_cancel(&flag), Err(Error::Cancelled)));
        assert!(check_cancel(never_cancelled()).is_ok());
    }

    proptest! {
        /// Any unicode, any length: never a panic, at most `limit` characters, a prefix kept.
        #[test]
        fn shorten_cuts_any_text_on_a_character_boundary(text in ".{0,200}", limit in 3usize..100) {
            let cut = shorten(&text, limit);
            prop_assert!(cut.chars().count() <= limit);
            if text.chars().count() <= limit {
                prop_assert_eq!(&cut, &text);
            } else {
                prop_assert!(cut.ends_with("..."));
                prop_assert!(text.starts_with(cut.trim_end_matches("...")));
            }
        }
    }

    #[test]
    fn shorten_cuts_a_long_euro_string() {
        let cut = shorten(&"\u{20ac}".repeat(100), 80);
        assert_eq!(cut.chars().count(), 80);
        assert!(cut.ends_with("..."));
    }
}
