//! The residuals e_i = |A_i| - g (Eq. 12), the cost (Eq. 13 and its L2 twin) and their Jacobian.
//!
//! The L2 cost is 1/2 sum e_i^2, as `scipy.optimize.least_squares` reports `cost`: every cost the
//! package reports (the cost function, a calibration's cost, the optimizers' histories) and the
//! one the optimizers minimise are that, so the two never differ by a factor of 2.

#[cfg(target_arch = "x86_64")]
use super::lanes::{Avx2, Avx2Isa};
use super::lanes::{Lanes4, Portable};
use super::params::N_PARAMS;
use super::sensor::Sensor;
use crate::error::{check_cancel, never_cancelled, try_with_capacity, Error, Result, Shown};
use std::sync::atomic::AtomicBool;

/// Rows a row-by-row loop does between two looks at its cancel flag (well under a millisecond).
const ROWS_PER_POLL: usize = 4096;
use nalgebra::Vector3;

/// How residuals are summed into a cost.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Loss {
    /// Eq. (13): sum of |e_i|, the paper's cost.
    L1,
    /// 1/2 sum of e_i^2: the maximum-likelihood cost under Gaussian noise, scaled as
    /// `scipy.optimize.least_squares` reports its `cost`.
    L2,
}

impl Loss {
    /// Every loss, in the order their names are listed (`_core.LOSSES`).
    pub const ALL: [Loss; 2] = [Loss::L1, Loss::L2];

    /// The loss's name: "l1" or "l2".
    pub fn name(self) -> &'static str {
        match self {
            Loss::L1 => "l1",
            Loss::L2 => "l2",
        }
    }

    /// Parses "l1" or "l2".
    pub fn parse(name: &str) -> Result<Self> {
        crate::error::parse_choice("loss", name, &Self::ALL, Self::name)
    }

    /// The contribution of one residual: |e| or e^2 / 2.
    #[inline]
    pub fn term(self, e: f64) -> f64 {
        self.finish(self.unscaled_term(e))
    }

    /// |e| or e^2: the terms as summed; [`Loss::finish`] scales the sum once.
    #[inline]
    fn unscaled_term(self, e: f64) -> f64 {
        match self {
            Loss::L1 => e.abs(),
            Loss::L2 => e * e,
        }
    }

    /// The cost of a sum of unscaled terms: the sum (L1) or half of it (L2). Halving is exact,
    /// so the cost equals the sum of [`Loss::term`]s to the bit.
    #[inline(always)]
    fn finish(self, sum: f64) -> f64 {
        match self {
            Loss::L1 => sum,
            Loss::L2 => 0.5 * sum,
        }
    }

    /// [`Loss::unscaled_term`] of four residuals at once.
    #[inline(always)]
    fn terms<V: Lanes4>(self, e: V) -> V {
        match self {
            Loss::L1 => e.abs(),
            Loss::L2 => e.mul(e),
        }
    }
}

/// Checks that `raw` holds whole rows of three finite values.
pub(crate) fn check_rows(field: &str, raw: &[f64]) -> Result<usize> {
    if !raw.len().is_multiple_of(3) {
        return Err(Error::invalid(
            field,
            format!("{} values", raw.len()),
            "rows of 3 (x, y, z)",
        ));
    }
    crate::error::ensure_finite(field, raw)?;
    Ok(raw.len() / 3)
}

/// Row i of a row-major n x 3 array.
#[inline]
pub(crate) fn row(raw: &[f64], i: usize) -> Vector3<f64> {
    Vector3::new(raw[3 * i], raw[3 * i + 1], raw[3 * i + 2])
}

/// Groups of four rows that go through [`Sensor::norms_of_groups`] together, so that their
/// chains of dependent sweeps overlap: six, the 24 positions of Sec. 3.3 at once (measured
/// against two and three: 130 and 133 ns per evaluation at Table 1, against 115).
const GROUPS: usize = 6;

/// |A_i| of raw rows, NaN where the model cannot be inverted: four rows from row `i` on, or
/// one.
enum Norms<V> {
    Group(usize, V),
    Row(usize, f64),
}

/// Calls `visit` with |A_i| of each raw row N_i (row-major, n x 3): in [`Norms::Group`]s while
/// whole groups of four remain, which go through [`Sensor::norms_of_groups`] in lanes of `V`
/// ([`GROUPS`] groups at a time, then one), then the last n mod 4 rows through
/// [`Sensor::inverse`]. The one place that turns raw rows into norms, so that residuals and
/// cost agree to the last bit.
#[inline(always)]
fn for_each_norm<V: Lanes4>(
    isa: V::Isa,
    sensor: &Sensor,
    raw: &[f64],
    mut visit: impl FnMut(Norms<V>),
) {
    let mut start = groups_of::<V, GROUPS>(isa, sensor, raw, 0, &mut visit);
    start = groups_of::<V, 1>(isa, sensor, raw, start, &mut visit);
    for i in start..raw.len() / 3 {
        let norm = sensor.inverse(&row(raw, i)).map_or(f64::NAN, |a| a.norm());
        visit(Norms::Row(i, norm));
    }
}

/// [`for_each_norm`]'s batches of G groups of four rows from row `start` on, as long as whole
/// batches remain; returns the first row left.
#[inline(always)]
fn groups_of<V: Lanes4, const G: usize>(
    isa: V::Isa,
    sensor: &Sensor,
    raw: &[f64],
    mut start: usize,
    visit: &mut impl FnMut(Norms<V>),
) -> usize {
    let rows = 4 * G;
    while start + rows <= raw.len() / 3 {
        let norms = sensor.norms_of_groups::<V, G>(isa, &raw[3 * start..3 * (start + rows)]);
        for (k, &norms) in norms.iter().enumerate() {
            visit(Norms::Group(start + 4 * k, norms));
        }
        start += rows;
    }
    start
}

/// Writes e_i = |A_i| - g for each raw row N_i into `out`; NaN where the model cannot be
/// inverted.
#[inline]
pub fn residuals_into(sensor: &Sensor, raw: &[f64], g: f64, out: &mut [f64]) {
    for_each_norm::<Portable>((), sensor, raw, |norms| match norms {
        Norms::Group(i, norms) => {
            for (e, norm) in out[i..i + 4].iter_mut().zip(norms.to_array()) {
                *e = norm - g;
            }
        }
        Norms::Row(i, norm) => out[i] = norm - g,
    });
}

/// The cost of residuals `e` as [`cost`] sums it, to the bit, by the same lane operations: four
/// partial sums of the terms (sum l holds rows l, l + 4, ... of the whole groups of four),
/// added as [`Lanes4::sum`] does, plus the sum of the last n mod 4 terms in turn; +inf if any
/// residual is NaN (a row the model cannot invert). Summed in lanes, the cost need not wait for
/// n dependent additions.
pub fn total_cost(e: &[f64], loss: Loss) -> f64 {
    let grouped = e.len() / 4 * 4;
    let mut sums = Portable::splat((), 0.0);
    for group in e[..grouped].chunks_exact(4) {
        let group = [group[0], group[1], group[2], group[3]];
        sums = sums.add(loss.terms(Portable::load((), group)));
    }
    let tail = e[grouped..]
        .iter()
        .fold(0.0, |tail, &e| tail + loss.unscaled_term(e));
    not_nan_or_infinite(loss.finish(sums.sum() + tail))
}

/// A cost that is NaN came from a row the model cannot invert: +inf, the optimizers' "refused".
#[inline(always)]
fn not_nan_or_infinite(total: f64) -> f64 {
    if total.is_nan() {
        f64::INFINITY
    } else {
        total
    }
}

/// Eq. (10) row by row: raw outputs N (n x 3) for specific forces `a` (n x 3); an error names
/// a row that is not finite or whose output overflows.
pub fn forward_rows(sensor: &Sensor, a: &[f64]) -> Result<Vec<f64>> {
    forward_rows_cancellable(sensor, a, never_cancelled())
}

/// [`forward_rows`], ending with [`Error::Cancelled`] once `cancel` is set.
pub fn forward_rows_cancellable(
    sensor: &Sensor,
    a: &[f64],
    cancel: &AtomicBool,
) -> Result<Vec<f64>> {
    check_rows("A", a)?;
    let mut out = try_with_capacity(a.len(), "the raw outputs")?;
    for i in 0..a.len() / 3 {
        if i % ROWS_PER_POLL == 0 {
            check_cancel(cancel)?;
        }
        let n = sensor.forward(&row(a, i));
        if !n.iter().all(|v| v.is_finite()) {
            return Err(Error::invalid(
                "A",
                format!(
                    "row {i} = {} whose raw output overflows",
                    shown_row(&row(a, i))
                ),
                "specific forces the model maps to finite outputs",
            ));
        }
        out.extend(n.iter());
    }
    Ok(out)
}

/// The exact inverse row by row: specific forces (n x 3) for raw outputs `raw` (n x 3); an
/// error names the first row that no specific force produces.
pub fn inverse_rows(sensor: &Sensor, raw: &[f64]) -> Result<Vec<f64>> {
    inverse_rows_cancellable(sensor, raw, never_cancelled())
}

/// [`inverse_rows`], ending with [`Error::Cancelled`] once `cancel` is set.
pub fn inverse_rows_cancellable(
    sensor: &Sensor,
    raw: &[f64],
    cancel: &AtomicBool,
) -> Result<Vec<f64>> {
    check_rows("N", raw)?;
    let mut out = try_with_capacity(raw.len(), "the specific forces")?;
    for i in 0..raw.len() / 3 {
        if i % ROWS_PER_POLL == 0 {
            check_cancel(cancel)?;
        }
        let n = row(raw, i);
        let a = sensor.inverse(&n).ok_or_else(|| {
            Error::invalid(
                "N",
                format!("row {i} = {}", shown_row(&n)),
                "raw outputs the parameters can invert (check units and parameters)",
            )
        })?;
        out.extend(a.iter());
    }
    Ok(out)
}

/// The residuals as a vector, after checking the inputs; an error names the first row the
/// model cannot invert.
pub fn residuals(sensor: &Sensor, raw: &[f64], g: f64) -> Result<Vec<f64>> {
    residuals_cancellable(sensor, raw, g, never_cancelled())
}

/// Rows of one block of [`residuals_cancellable`]: whole batches of [`GROUPS`] groups of four
/// (about [`ROWS_PER_POLL`]), so that every row takes the path it takes in one pass over all.
const RESIDUAL_BLOCK_ROWS: usize = 4 * GROUPS * (ROWS_PER_POLL / (4 * GROUPS));

/// [`residuals`], computed in blocks of [`RESIDUAL_BLOCK_ROWS`] rows with a look at `cancel`
/// between blocks ([`Error::Cancelled`]): the same bits as one pass.
pub fn residuals_cancellable(
    sensor: &Sensor,
    raw: &[f64],
    g: f64,
    cancel: &AtomicBool,
) -> Result<Vec<f64>> {
    check_g(g)?;
    let n = check_rows("raw", raw)?;
    // Reserved, not zeroed: each block's pages are first touched in the polled loop.
    let mut out = try_with_capacity(n, "the residuals")?;
    for block in raw.chunks(3 * RESIDUAL_BLOCK_ROWS) {
        check_cancel(cancel)?;
        let start = out.len();
        out.resize(start + block.len() / 3, 0.0);
        residuals_into(sensor, block, g, &mut out[start..]);
    }
    match out.iter().position(|e| e.is_nan()) {
        Some(i) => Err(not_invertible(i, &row(raw, i))),
        None => Ok(out),
    }
}

/// [`cost`] after checking the inputs: g, and rows of three finite values.
pub fn checked_cost(sensor: &Sensor, raw: &[f64], g: f64, loss: Loss) -> Result<f64> {
    check_g(g)?;
    check_rows("N", raw)?;
    Ok(cost(sensor, raw, g, loss))
}

/// Eq. (13) (`Loss::L1`) or half the sum of squares (`Loss::L2`, as scipy's `least_squares`); +inf where the model cannot be
/// inverted. No allocation: this is the optimizers' hot path. On x86-64 processors with AVX2
/// the same code runs compiled for 256-bit vectors (four rows per instruction); Rust never fuses
/// a multiply and an add on its own, so both builds give the same bits.
#[inline]
pub fn cost(sensor: &Sensor, raw: &[f64], g: f64, loss: Loss) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if let Some(isa) = Avx2Isa::detect() {
        // SAFETY: the token says the processor supports AVX2.
        return unsafe { cost_avx2(isa, sensor, raw, g, loss) };
    }
    cost_in::<Portable>((), sensor, raw, g, loss)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn cost_avx2(isa: Avx2Isa, sensor: &Sensor, raw: &[f64], g: f64, loss: Loss) -> f64 {
    cost_in::<Avx2>(isa, sensor, raw, g, loss)
}

#[inline(always)]
fn cost_in<V: Lanes4>(isa: V::Isa, sensor: &Sensor, raw: &[f64], g: f64, loss: Loss) -> f64 {
    let mut sums = (V::splat(isa, 0.0), 0.0);
    add_terms::<V>(isa, sensor, raw, g, loss, &mut sums);
    not_nan_or_infinite(loss.finish(sums.0.sum() + sums.1))
}

/// Adds the cost's terms of the rows of `raw` to `sums` (the lanes' sums of whole groups, and
/// the per-row tail's). A NaN norm makes a NaN term and a NaN total, whatever else: the cost is
/// +inf then.
#[inline(always)]
fn add_terms<V: Lanes4>(
    isa: V::Isa,
    sensor: &Sensor,
    raw: &[f64],
    g: f64,
    loss: Loss,
    sums: &mut (V, f64),
) {
    let gravity = V::splat(isa, g);
    for_each_norm::<V>(isa, sensor, raw, |norms| match norms {
        Norms::Group(_, norms) => sums.0 = sums.0.add(loss.terms(norms.sub(gravity))),
        Norms::Row(_, norm) => sums.1 += loss.unscaled_term(norm - g),
    });
}

/// Rows of a block of [`checked_cost_cancellable`]: whole batches of [`GROUPS`] groups of four,
/// so that the lanes add the groups in the order one pass over all the rows does.
const COST_BLOCK_ROWS: usize = 4 * GROUPS * 2048;

/// [`checked_cost`] in blocks of [`COST_BLOCK_ROWS`] rows, ending with [`Error::Cancelled`] once
/// `cancel` is set (looked at between blocks): the same bits as [`cost`].
pub fn checked_cost_cancellable(
    sensor: &Sensor,
    raw: &[f64],
    g: f64,
    loss: Loss,
    cancel: &AtomicBool,
) -> Result<f64> {
    check_g(g)?;
    check_rows("N", raw)?;
    #[cfg(target_arch = "x86_64")]
    if let Some(isa) = Avx2Isa::detect() {
        // SAFETY: the token says the processor supports AVX2.
        return unsafe { cost_blocks_avx2(isa, sensor, raw, g, loss, cancel) };
    }
    cost_blocks::<Portable>((), sensor, raw, g, loss, cancel)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn cost_blocks_avx2(
    isa: Avx2Isa,
    sensor: &Sensor,
    raw: &[f64],
    g: f64,
    loss: Loss,
    cancel: &AtomicBool,
) -> Result<f64> {
    cost_blocks::<Avx2>(isa, sensor, raw, g, loss, cancel)
}

#[inline(always)]
fn cost_blocks<V: Lanes4>(
    isa: V::Isa,
    sensor: &Sensor,
    raw: &[f64],
    g: f64,
    loss: Loss,
    cancel: &AtomicBool,
) -> Result<f64> {
    let mut sums = (V::splat(isa, 0.0), 0.0);
    for block in raw.chunks(3 * COST_BLOCK_ROWS) {
        check_cancel(cancel)?;
        add_terms::<V>(isa, sensor, block, g, loss, &mut sums);
    }
    Ok(not_nan_or_infinite(loss.finish(sums.0.sum() + sums.1)))
}

/// The n x 15 Jacobian d e_i / d theta (row-major) and the residuals, both at `sensor`.
pub fn jacobian(sensor: &Sensor, raw: &[f64], g: f64) -> Result<(Vec<f64>, Vec<f64>)> {
    jacobian_cancellable(sensor, raw, g, never_cancelled())
}

/// [`jacobian`], ending with [`Error::Cancelled`] once `cancel` is set.
pub fn jacobian_cancellable(
    sensor: &Sensor,
    raw: &[f64],
    g: f64,
    cancel: &AtomicBool,
) -> Result<(Vec<f64>, Vec<f64>)> {
    check_g(g)?;
    let n = check_rows("raw", raw)?;
    // Reserved, not written: the pages are touched row by row inside the polled loop (zeroing
    // 15 n values first is a pass over 115 MB at a million rows that nothing interrupts).
    let mut jac = try_with_capacity(n.saturating_mul(N_PARAMS), "the Jacobian")?;
    let mut res = try_with_capacity(n, "the residuals")?;
    for i in 0..n {
        if i % ROWS_PER_POLL == 0 {
            check_cancel(cancel)?;
        }
        let a = sensor
            .inverse(&row(raw, i))
            .ok_or_else(|| not_invertible(i, &row(raw, i)))?;
        res.push(a.norm() - g);
        jac.extend_from_slice(&[0.0; N_PARAMS]);
        if !sensor.residual_gradient(&a, &mut jac[i * N_PARAMS..(i + 1) * N_PARAMS]) {
            return Err(Error::invalid(
                format!("raw[{i}]"),
                "a row whose specific force is zero",
                "rows measured under gravity",
            ));
        }
    }
    Ok((jac, res))
}

/// The error for raw row i (values `n`) that no specific force produces under the parameters.
pub(crate) fn not_invertible(i: usize, n: &Vector3<f64>) -> Error {
    Error::invalid(
        format!("raw[{i}]"),
        shown_row(n),
        "raw outputs the parameters can invert (check units and parameters)",
    )
}

fn shown_row(v: &Vector3<f64>) -> String {
    format!("[{}, {}, {}]", v[0].shown(), v[1].shown(), v[2].shown())
}

/// Standard gravity (m/s^2), the default g.
pub const STANDARD_GRAVITY: f64 = 9.80665;

/// The largest gravity accepted, in any unit of the data (the paper's is 9.80665 m/s^2).
pub const MAX_GRAVITY: f64 = 1e6;

/// g must be positive and at most [`MAX_GRAVITY`].
pub fn check_g(g: f64) -> Result<()> {
    if g > 0.0 && g <= MAX_GRAVITY {
        Ok(())
    } else {
        Err(Error::invalid(
            "g",
            g,
            format!("a local gravity in (0, {MAX_GRAVITY:e}] (m/s^2, or the unit of the data)"),
        ))
    }
}
