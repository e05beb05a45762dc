//! A deviation accumulated over a recording fed in chunks of rows: the phase of each column is
//! extended chunk by chunk ([`super::phase`]), so the answer is bit for bit that of one call on
//! the whole recording. It holds the phase (n + 1 doubles a column), not the samples.

use super::phase::{non_finite, Integrator, OFFSET_ROWS};
use super::{assemble, DataType, Deviation, PhaseSource, Sample, Settings, Table, TauSpec};
use crate::error::{Error, Result};
use std::sync::atomic::AtomicBool;

/// The state of a recording fed in chunks.
#[derive(Debug, Clone)]
pub struct Accumulator {
    rate_hz: f64,
    data: DataType,
    columns: usize,
    /// The first rows, row-major, until [`OFFSET_ROWS`] of them fix each column's offset.
    head: Vec<f64>,
    integrators: Vec<Integrator>,
    phases: Vec<Vec<f64>>,
    rows: usize,
    /// Set when a chunk overflowed part way: the state is no longer a prefix of a recording.
    broken: bool,
}

struct Stored<'a>(&'a [Vec<f64>]);

impl PhaseSource for Stored<'_> {
    fn phase(&mut self, c: usize) -> Result<&[f64]> {
        Ok(&self.0[c])
    }
}

impl Accumulator {
    /// An empty recording of `columns` columns at `rate_hz` of `data`.
    pub fn new(rate_hz: f64, data: DataType, columns: usize) -> Result<Self> {
        if !(rate_hz > 0.0 && rate_hz.is_finite()) {
            return Err(Error::invalid(
                "rate_hz",
                rate_hz,
                "a finite sample rate > 0 (Hz)",
            ));
        }
        if columns == 0 {
            return Err(Error::invalid("columns", 0u64, "at least one column"));
        }
        Ok(Accumulator {
            rate_hz,
            data,
            columns,
            head: Vec::new(),
            integrators: Vec::new(),
            phases: vec![Vec::new(); columns],
            rows: 0,
            broken: false,
        })
    }

    /// Rows taken in so far.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Appends a chunk of rows (its columns those of the recording). A chunk with a non-finite
    /// sample is refused whole, naming the sample's row in the recording.
    pub fn add<T: Sample>(&mut self, chunk: &Table<T>) -> Result<()> {
        if self.broken {
            return Err(Error::invalid(
                "accumulator",
                "a chunk that overflowed part way",
                "a fresh accumulator",
            ));
        }
        if chunk.columns() != self.columns {
            return Err(Error::invalid(
                "chunk",
                format!("{} columns", chunk.columns()),
                format!("{} columns, as the first chunk", self.columns),
            ));
        }
        for c in 0..self.columns {
            if chunk.column(c).any(|y| !y.is_finite()) {
                return Err(non_finite(c, self.rows, chunk.column(c)));
            }
        }
        if self.integrators.is_empty() {
            self.head.extend(
                (0..chunk.rows()).flat_map(|r| (0..self.columns).map(move |c| chunk.get(r, c))),
            );
            if self.head.len() >= OFFSET_ROWS * self.columns {
                self.start();
            }
        } else {
            self.extend(chunk, self.rows)?;
        }
        self.rows += chunk.rows();
        Ok(())
    }

    /// The rows held back so far become the start of every column's phase.
    fn start(&mut self) {
        let head = std::mem::take(&mut self.head);
        let table = Table::row_major(&head, self.columns).expect("the head holds whole rows");
        self.integrators = (0..self.columns)
            .map(|c| Integrator::new(table.column(c)))
            .collect();
        for phase in &mut self.phases {
            if self.data == DataType::Rate {
                phase.push(0.0);
            }
        }
        // The head's samples are finite and few: its integral cannot overflow.
        let _ = self.extend(&table, 0);
    }

    fn extend<T: Sample>(&mut self, chunk: &Table<T>, row0: usize) -> Result<()> {
        let tau0 = 1.0 / self.rate_hz;
        for c in 0..self.columns {
            self.phases[c].reserve(chunk.rows());
            self.integrators[c].extend(chunk.column(c), self.data, tau0, &mut self.phases[c]);
            if let Err(e) = self.integrators[c].check_finite(c, row0, chunk.column(c)) {
                self.broken = true;
                return Err(e);
            }
        }
        Ok(())
    }

    /// The deviation of the rows so far, as [`super::allan_deviation`] gives it for them read
    /// whole (`settings.rate_hz` and `settings.data` are the accumulator's).
    pub fn deviation(
        &self,
        taus: &TauSpec,
        settings: &Settings,
        cancel: &AtomicBool,
    ) -> Result<Deviation> {
        let settings = Settings {
            rate_hz: self.rate_hz,
            data: self.data,
            ..*settings
        };
        if self.rows < 2 {
            return Err(Error::invalid(
                "x",
                format!("{} sample", self.rows),
                "at least 2 samples per column",
            ));
        }
        if self.integrators.is_empty() {
            // Fewer rows than fix the offsets: their phases, as one call makes them.
            let mut fresh = self.clone();
            fresh.start();
            return fresh.deviation(taus, &settings, cancel);
        }
        for (c, integrator) in self.integrators.iter().enumerate() {
            integrator.check_varies(c)?;
        }
        assemble(
            self.phases[0].len(),
            self.columns,
            taus,
            &settings,
            cancel,
            &mut Stored(&self.phases),
        )
    }
}
