//! The phase of each column, built sample by sample in row order: a recording read whole
//! ([`PhaseBuffer::column`]) and one fed in chunks ([`super::Accumulator`]) run the same operations in
//! the same order, so they give the same bits.
//!
//! Rate data y become phase x(0) = 0, x(i+1) = tau0 sum_{k<=i} (y(k) - y_ref), y_ref the mean of
//! the first [`OFFSET_ROWS`] samples (all of them when fewer). allantools subtracts the mean of
//! the whole record; every deviation here is a difference of order >= 2 of the phase, blind to
//! the line that the two offsets' difference adds, so only the rounding differs (by ~n eps
//! (y_ref - mean) / sigma, ~1e-12 relative at n = 1e7). A chunk then needs no look ahead.

use super::{DataType, Sample, Table};
use crate::error::{try_with_capacity, Error, Result, Shown};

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
    /// state lives in locals and the phase goes straight into the reserved slots: through `self`
    /// or `Vec::push` it would be stored and reloaded every sample, on the chain of additions.
    pub fn extend(
        &mut self,
        samples: impl ExactSizeIterator<Item = f64>,
        data: DataType,
        tau0: f64,
        out: &mut Vec<f64>,
    ) {
        let (offset, first, rate) = (self.offset, self.first, data == DataType::Rate);
        let (mut cumulative, mut varies) = (self.cumulative, self.varies);
        let count = samples.len();
        out.reserve(count);
        let mut written = 0;
        for (slot, y) in out.spare_capacity_mut()[..count].iter_mut().zip(samples) {
            cumulative += y - offset;
            varies |= y != first;
            slot.write(if rate { cumulative * tau0 } else { y });
            written += 1;
        }
        // SAFETY: the loop initialised the first `written` (<= count, reserved) spare slots.
        unsafe { out.set_len(out.len() + written) };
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

/// One reused buffer for a table's phases, one column at a time. Each phase starts on a cache
/// line: the kernels' 32-byte loads at multiples of 4 samples then never straddle two lines,
/// whatever the offset at which the allocator placed the buffer (with it and the longer octave
/// chains, which alone changed nothing: 0.163-0.169 s against 0.172-0.178 s for 10^7 x 3
/// samples, octave taus, one core, best of 5 calls in each of 3 alternating runs).
pub(super) struct PhaseBuffer {
    buffer: Vec<f64>,
}

/// Doubles in a 64-byte cache line.
const LINE: usize = 64 / std::mem::size_of::<f64>();

impl PhaseBuffer {
    /// Room for a phase of `n` doubles, on 2 MiB pages where Linux offers them: first touching
    /// 10^7 doubles on 4 KiB pages is 20 000 page faults, which took longer than integrating
    /// them.
    pub fn new(n: usize) -> Result<Self> {
        let mut buffer = try_with_capacity(n + LINE, "phase")?;
        advise_huge_pages(&mut buffer);
        Ok(PhaseBuffer { buffer })
    }

    /// Column `c`'s phase, refusing a non-finite or constant column.
    pub fn column<T: Sample>(
        &mut self,
        table: &Table<T>,
        c: usize,
        data: DataType,
        tau0: f64,
    ) -> Result<&[f64]> {
        let out = &mut self.buffer;
        let lead = out.as_ptr().align_offset(64).min(LINE);
        out.clear();
        out.resize(lead, 0.0);
        if data == DataType::Rate {
            out.push(0.0);
        }
        let mut integrator = Integrator::new(table.column(c));
        integrator.extend(table.column(c), data, tau0, out);
        integrator.check_finite(c, 0, table.column(c))?;
        integrator.check_varies(c)?;
        Ok(&out[lead..])
    }
}

#[cfg(target_os = "linux")]
fn advise_huge_pages(buffer: &mut Vec<f64>) {
    const HUGE_PAGE: usize = 2 << 20;
    let start = buffer.as_mut_ptr() as usize;
    let end = start + buffer.capacity() * std::mem::size_of::<f64>();
    let (lo, hi) = (
        start.next_multiple_of(HUGE_PAGE),
        end / HUGE_PAGE * HUGE_PAGE,
    );
    if lo < hi {
        // SAFETY: [lo, hi) lies inside the buffer's allocation, mapped while `buffer` lives;
        // MADV_HUGEPAGE changes how pages are backed, not what they hold. Its failure leaves
        // 4 KiB pages, so the result is not needed.
        unsafe { libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE) };
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge_pages(_buffer: &mut Vec<f64>) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_phase_starts_on_a_cache_line_and_holds_the_integral() {
        let y: Vec<f64> = (0..50).map(|i| (i % 7) as f64).collect();
        let table = Table::row_major(&y, 1).unwrap();
        let mut buffer = PhaseBuffer::new(51).unwrap();
        let offset = y[..].iter().take(OFFSET_ROWS).sum::<f64>() / 50.0;
        for data in [DataType::Rate, DataType::Phase] {
            let phase = buffer.column(&table, 0, data, 0.5).unwrap();
            assert_eq!(phase.as_ptr() as usize % 64, 0);
            let expected: Vec<f64> = match data {
                DataType::Rate => std::iter::once(0.0)
                    .chain(y.iter().scan(0.0, |s, v| {
                        *s += v - offset;
                        Some(*s * 0.5)
                    }))
                    .collect(),
                DataType::Phase => y.clone(),
            };
            assert_eq!(phase, &expected[..]);
        }
    }
}
