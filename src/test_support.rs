//! Helpers shared by the unit tests of the core.

use crate::error::Error;

/// The field an [`Error::InvalidArgument`] names; panics on any other error.
pub fn field(err: &Error) -> &str {
    match err {
        Error::InvalidArgument { field, .. } => field,
        other => panic!("expected InvalidArgument, got {other:?}"),
    }
}

/// What an [`Error::InvalidArgument`] says was expected; panics on any other error.
pub fn expected(err: &Error) -> &str {
    match err {
        Error::InvalidArgument { expected, .. } => expected,
        other => panic!("expected InvalidArgument, got {other:?}"),
    }
}
