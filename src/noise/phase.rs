//! The phase of each column, built sample by sample in row order: a recording read whole
//! ([`table_phase`]) and one fed in chunks ([`super::Accumulator`]) run the same operations in
//! the same order, so they give the same bits.
//!
//! Rate data y become phase x(0) = 0, x(i+1) = tau0 sum_{k<=i} (y(k) - y_ref), y_ref the mean of
//! the first [`OFFSET_ROWS`] samples (all of them when fewer). allantools subtracts the mean of
//! the whole record; every deviation here is a difference of order >= 2 of the phase, blind to
//! the line that the two offsets' difference adds, so only the rounding differs (by ~n eps
//! (y_ref - mean) / sigma, ~1e-12 relative at n = 1e7). A chunk then needs no look ahead.

use super::{DataType, Sample, Table};
use crate::error::{Error, Result, Shown};

/// Samples whose mean y_ref is taken off a rate before it is integrated.
pub const OFFSET_ROWS: usize = 4096;

/// The running integral of one column, and what its checks need.
#[derive(Debug, Clone, Copy)]
pub(super) struct Integrator {
    offset: f64,
    cumulative: f64,
    first: f64,
    varies: bool,
}

impl Integrator {
    /// Starts from the first samples of the column (at most [`OFFSET_ROWS`] are read).
    pub fn new(head: impl Iterator<Item = f64>) -> Self {
        let (mut total, mut count, mut first) = (0.0, 0usize, f64::NAN);
        for y in head.take(OFFSET_ROWS) {
            if count == 0 {
                first = y;
            }
            total += y;
            count += 1;
        }
        Integrator {
            offset: total / count.max(1) as f64,
            cumulative: 0.0,
            first,
            varies: false,
        }
    }

    /// Writes the phase of `samples` into `out`, continuing the column (`data`, tau0). The
    /// state lives in locals for the loop: through `self` it would be stored and reloaded every
    /// sample, on the chain of additions.
    pub fn extend(
        &mut self,
        samples: impl Iterator<Item = f64>,
        data: DataType,
        tau0: f64,
        out: &mut Vec<f64>,
    ) {
        let (offset, first) = (self.offset, self.first);
        let (mut cumulative, mut varies) = (self.cumulative, self.varies);
        let mut step = |y: f64| {
            cumulative += y - offset;
            varies |= y != first;
            cumulative
        };
        match data {
            DataType::Rate => out.extend(samples.map(|y| step(y) * tau0)),
            DataType::Phase => out.extend(samples.inspect(|&y| {
                step(y);
            })),
        }
        (self.cumulative, self.varies) = (cumulative, varies);
    }

    /// A non-finite integral: the first non-finite sample of `samples` (rows from `row0`) of
    /// column `c`, or an overflow.
    pub fn check_finite(
        &self,
        c: usize,
        row0: usize,
        samples: impl Iterator<Item = f64>,
    ) -> Result<()> {
        if self.cumulative.is_finite() {
            return Ok(());
        }
        Err(non_finite(c, row0, samples))
    }

    /// A column that never left its first value has no noise to characterise.
    pub fn check_varies(&self, c: usize) -> Result<()> {
        if self.varies {
            return Ok(());
        }
        Err(Error::invalid(
            format!("x[:, {c}]"),
            format!("a constant signal ({})", self.first.shown()),
            "a signal that varies (a constant one has no noise to characterise)",
        ))
    }
}

/// The error for a column whose integral is not finite: its first non-finite sample, or a sum
/// that overflows.
pub(super) fn non_finite(c: usize, row0: usize, samples: impl Iterator<Item = f64>) -> Error {
    let mut samples = samples.enumerate();
    match samples.find(|(_, y)| !y.is_finite()) {
        Some((r, y)) => Error::invalid(format!("x[{}, {c}]", row0 + r), y, "a finite sample"),
        None => Error::invalid(
            format!("x[:, {c}]"),
            "samples whose sum overflows",
            "samples below ~1e300",
        ),
    }
}

/// Phase samples from `rows` samples.
pub(super) fn phase_len(rows: usize, data: DataType) -> usize {
    rows + usize::from(data == DataType::Rate)
}

/// Column `c`'s phase into `out` (cleared first), refusing a non-finite or constant column.
pub(super) fn table_phase<T: Sample>(
    table: &Table<T>,
    c: usize,
    data: DataType,
    tau0: f64,
    out: &mut Vec<f64>,
) -> Result<()> {
    out.clear();
    if data == DataType::Rate {
        out.push(0.0);
    }
    let mut integrator = Integrator::new(table.column(c));
    integrator.extend(table.column(c), data, tau0, out);
    integrator.check_finite(c, 0, table.column(c))?;
    integrator.check_varies(c)
}
