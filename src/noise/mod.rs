//! Noise characterisation of a sensor's output: the overlapping, modified, overlapping Hadamard
//! and total deviations of rate or phase data exactly as allantools defines them (NIST SP 1065),
//! their equivalent degrees of freedom and chi-square confidence intervals, the noise terms of
//! IEEE Std 952 fitted to them, and a generator of such noise.
//!
//! Rate data y (allantools' "freq") become phase by x(0) = 0, x(i+1) = tau0 sum_{k<=i} (y(k) - mean y)
//! (allantools `frequency2phase`), so n rate samples give n + 1 phase samples; phase data are
//! used as they are (see `phase` for the offset taken off a rate). The data are read where they
//! lie (any numeric type, any row/column stride); one column's phase, n + 1 doubles, is the only
//! buffer, so a table of k columns needs 1/k of its size (in doubles) besides itself. A
//! recording fed in chunks accumulates the same phase ([`Accumulator`]).

mod accumulate;
mod correlation;
mod deviation;
mod edf;
mod gamma;
mod model;
mod phase;
mod simulate;
mod taus;
#[cfg(test)]
mod tests;

pub use accumulate::Accumulator;
pub use edf::{confidence_interval, edf_greenhall, edf_simple, edf_totdev, ONE_SIGMA_CI};
pub use gamma::{chi2_ppf, inverse_regularized_gamma_p, ln_gamma, regularized_gamma_p};
pub use model::{fit_noise, slope_line, term_basis, NoiseFit, Term, FIT_TAU_RATIO, TERMS};
pub use phase::OFFSET_ROWS;
pub use simulate::{simulate_noise, NoiseSpec};
pub use taus::{averaging_factors, term_count, TauSpec};

use crate::error::{Error, Result};
use std::sync::atomic::{AtomicBool, Ordering};

/// The deviations this module computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Overlapping Allan deviation (SP 1065 eq. 11; allantools `oadev`).
    Overlapping,
    /// Modified Allan deviation (eq. 14; `mdev`).
    Modified,
    /// Overlapping Hadamard deviation (eq. 20; `ohdev`).
    Hadamard,
    /// Total deviation (eq. 25; `totdev`).
    Total,
}

impl Kind {
    pub const NAMES: [&'static str; 4] = ["overlapping", "modified", "hadamard", "total"];

    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "overlapping" => Ok(Kind::Overlapping),
            "modified" => Ok(Kind::Modified),
            "hadamard" => Ok(Kind::Hadamard),
            "total" => Ok(Kind::Total),
            other => Err(Error::invalid(
                "kind",
                format!("{other:?}"),
                "\"overlapping\", \"modified\", \"hadamard\" or \"total\"",
            )),
        }
    }

    pub fn name(self) -> &'static str {
        Kind::NAMES[self as usize]
    }

    /// d, the order of the phase difference (2: Allan, 3: Hadamard) for the EDF.
    fn difference_order(self) -> i32 {
        if self == Kind::Hadamard {
            3
        } else {
            2
        }
    }
}

/// What the samples are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DataType {
    /// A rate (angular rate, specific force; allantools "freq").
    Rate,
    /// Its integral (angle, velocity; allantools "phase").
    Phase,
}

impl DataType {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "rate" => Ok(DataType::Rate),
            "phase" => Ok(DataType::Phase),
            other => Err(Error::invalid(
                "data",
                format!("{other:?}"),
                "\"rate\" or \"phase\"",
            )),
        }
    }
}

/// How the equivalent degrees of freedom are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EdfMethod {
    /// Greenhall & Riley (allantools `edf_greenhall`); the total deviation uses SP 1065 table 7.
    Greenhall,
    /// SP 1065 table 5 (allantools `edf_simple`).
    Simple,
}

impl EdfMethod {
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "greenhall" => Ok(EdfMethod::Greenhall),
            "simple" => Ok(EdfMethod::Simple),
            other => Err(Error::invalid(
                "edf",
                format!("{other:?}"),
                "\"greenhall\" or \"simple\"",
            )),
        }
    }
}

/// A sample value of any numeric type, read as a double.
pub trait Sample: Copy + Send + Sync {
    fn value(self) -> f64;
}

macro_rules! sample_as_f64 {
    ($($t:ty),*) => {$(
        impl Sample for $t {
            #[inline]
            fn value(self) -> f64 {
                self as f64
            }
        }
    )*};
}
sample_as_f64!(f64, f32, i8, i16, i32, i64, u8, u16, u32, u64);

/// Columns of samples borrowed where they lie: sample (r, c) is `data[r * row_stride + c * column_stride]`.
#[derive(Debug, Clone, Copy)]
pub struct Table<'a, T> {
    data: &'a [T],
    rows: usize,
    columns: usize,
    row_stride: usize,
    column_stride: usize,
}

impl<'a, T: Sample> Table<'a, T> {
    pub fn new(
        data: &'a [T],
        rows: usize,
        columns: usize,
        row_stride: usize,
        column_stride: usize,
    ) -> Result<Self> {
        let last = (rows.max(1) - 1) * row_stride + (columns.max(1) - 1) * column_stride;
        if rows == 0 || columns == 0 || last >= data.len() {
            return Err(Error::invalid(
                "x",
                format!("{} values for {rows} x {columns} samples", data.len()),
                "a non-empty table inside its buffer",
            ));
        }
        Ok(Table {
            data,
            rows,
            columns,
            row_stride,
            column_stride,
        })
    }

    /// A C-ordered (rows, columns) table.
    pub fn row_major(data: &'a [T], columns: usize) -> Result<Self> {
        Self::new(data, data.len() / columns.max(1), columns, columns, 1)
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn columns(&self) -> usize {
        self.columns
    }

    #[inline]
    fn get(&self, r: usize, c: usize) -> f64 {
        self.data[r * self.row_stride + c * self.column_stride].value()
    }

    /// Column `c`'s samples in row order. An indexed range, not `step_by`: the latter's fold is
    /// an outlined call that keeps the loop's state in memory, which halved the phase's speed.
    fn column(&self, c: usize) -> impl ExactSizeIterator<Item = f64> + '_ {
        let stride = self.row_stride;
        let first = c * self.column_stride;
        // Table::new checked that the last sample lies inside the buffer.
        let column = &self.data[first..=first + (self.rows - 1) * stride];
        (0..self.rows).map(move |r| column[r * stride].value())
    }
}

/// Everything [`allan_deviation`] needs besides the data and the taus.
#[derive(Debug, Clone, Copy)]
pub struct Settings {
    pub rate_hz: f64,
    pub kind: Kind,
    pub data: DataType,
    /// The noise exponent alpha assumed for the EDF (0: white rate noise).
    pub alpha: i32,
    pub edf: EdfMethod,
    /// The confidence of the intervals (ONE_SIGMA_CI: one sigma).
    pub ci: f64,
}

/// Deviations of every column at every tau, tau-major: `dev[t * columns + c]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Deviation {
    /// Averaging factors m, tau = m / rate.
    pub factors: Vec<usize>,
    /// tau in seconds.
    pub taus: Vec<f64>,
    pub columns: usize,
    pub dev: Vec<f64>,
    pub ci_low: Vec<f64>,
    pub ci_high: Vec<f64>,
    /// Equivalent degrees of freedom per tau (the same for every column).
    pub edf: Vec<f64>,
    /// Terms of the sum per tau (allantools' `ns`).
    pub terms: Vec<usize>,
    /// Phase samples the deviations come from (n + 1 for n rate samples).
    pub phase_samples: usize,
}

fn check_settings(settings: &Settings) -> Result<()> {
    if !(settings.rate_hz > 0.0 && settings.rate_hz.is_finite()) {
        return Err(Error::invalid(
            "rate_hz",
            settings.rate_hz,
            "a finite sample rate > 0 (Hz)",
        ));
    }
    edf::check_confidence(settings.ci)
}

/// The EDF at factor m from n phase samples.
fn degrees_of_freedom(settings: &Settings, m: usize, n: usize) -> Result<f64> {
    let (mf, nf, alpha) = (m as f64, n as f64, settings.alpha);
    match (settings.edf, settings.kind) {
        (EdfMethod::Simple, _) => Ok(edf_simple(nf, mf, alpha)),
        (EdfMethod::Greenhall, Kind::Total) => Ok(edf_totdev(nf, mf, alpha)),
        (EdfMethod::Greenhall, kind) => edf_greenhall(
            alpha,
            kind.difference_order(),
            mf,
            nf,
            true,
            kind == Kind::Modified,
        ),
    }
}

/// Where [`assemble`] gets each column's phase from.
trait PhaseSource {
    fn phase(&mut self, c: usize) -> Result<&[f64]>;
}

/// A table's columns integrated one at a time into one reused buffer. (Integrating several
/// columns per pass over the rows read the input less often but took longer: each further
/// buffer is fresh memory, and first touching it cost more than a pass over the input.)
struct TablePhases<'t, 'a, T> {
    table: &'t Table<'a, T>,
    data: DataType,
    tau0: f64,
    buffer: phase::PhaseBuffer,
}

impl<T: Sample> PhaseSource for TablePhases<'_, '_, T> {
    fn phase(&mut self, c: usize) -> Result<&[f64]> {
        self.buffer.column(self.table, c, self.data, self.tau0)
    }
}

/// The deviation of `settings.kind` of every column of `table` at the taus of `taus`, with EDF
/// and confidence intervals. Setting `cancel` stops it within a block of work.
pub fn allan_deviation<T: Sample>(
    table: &Table<T>,
    taus: &TauSpec,
    settings: &Settings,
    cancel: &AtomicBool,
) -> Result<Deviation> {
    check_settings(settings)?;
    if table.rows() < 2 {
        return Err(Error::invalid(
            "x",
            format!("{} sample", table.rows()),
            "at least 2 samples per column",
        ));
    }
    let n = phase::phase_len(table.rows(), settings.data);
    let mut source = TablePhases {
        table,
        data: settings.data,
        tau0: 1.0 / settings.rate_hz,
        buffer: phase::PhaseBuffer::new(n)?,
    };
    assemble(n, table.columns(), taus, settings, cancel, &mut source)
}

/// The deviations of `columns` phases of `n` samples each, as `source` hands them out.
fn assemble<S: PhaseSource>(
    n: usize,
    columns: usize,
    taus: &TauSpec,
    settings: &Settings,
    cancel: &AtomicBool,
    source: &mut S,
) -> Result<Deviation> {
    check_settings(settings)?;
    let factors = averaging_factors(taus, settings.kind, n, settings.rate_hz)?;
    let terms: Vec<usize> = factors
        .iter()
        .map(|&m| term_count(settings.kind, n, m))
        .collect();
    let edf = factors
        .iter()
        .map(|&m| degrees_of_freedom(settings, m, n))
        .collect::<Result<Vec<f64>>>()?;
    let k = factors.len();
    let mut dev = vec![0.0; k * columns];
    let mut sums = vec![0.0; k];
    for c in 0..columns {
        if cancel.load(Ordering::Relaxed) {
            return Err(deviation::cancelled());
        }
        let phase = source.phase(c)?;
        deviation::sums(settings.kind, phase, &factors, &mut sums, cancel)?;
        for t in 0..k {
            dev[t * columns + c] = deviation::deviation(
                settings.kind,
                sums[t],
                factors[t],
                n,
                terms[t],
                settings.rate_hz,
            );
        }
    }
    // The interval of a unit deviation per tau, scaled by each column's.
    let unit: Vec<(f64, f64)> = edf
        .iter()
        .map(|&e| confidence_interval(1.0, e, settings.ci))
        .collect::<Result<_>>()?;
    let ci_low = dev
        .iter()
        .enumerate()
        .map(|(i, d)| d * unit[i / columns].0)
        .collect();
    let ci_high = dev
        .iter()
        .enumerate()
        .map(|(i, d)| d * unit[i / columns].1)
        .collect();
    let taus = factors
        .iter()
        .map(|&m| m as f64 / settings.rate_hz)
        .collect();
    Ok(Deviation {
        factors,
        taus,
        columns,
        dev,
        ci_low,
        ci_high,
        edf,
        terms,
        phase_samples: n,
    })
}
