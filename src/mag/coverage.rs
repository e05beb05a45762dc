//! How much of the sphere the motion covered: equal-area cells of the raw directions about a
//! centre, the directions' scatter, and the per-sample weights that balance the cells.

use super::problem::polled_blocks;
use crate::error::{check_cancel, Error, Result};
use nalgebra::Matrix3;
use std::sync::atomic::AtomicBool;

/// Bands of equal height in z (equal area, Archimedes) of the coverage grid.
pub const BANDS: usize = 8;
/// Sectors of equal longitude per band.
pub const SECTORS: usize = 16;
/// Cells of the grid.
pub const CELLS: usize = BANDS * SECTORS;

/// The coverage of a set of samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    /// Samples per cell, band-major.
    pub counts: Vec<usize>,
    /// Fraction of the cells holding a sample.
    pub fraction: f64,
    /// Eigenvalues of (1/n) sum u u^T of the unit directions u, ascending (sum 1; 1/3 each for
    /// an even cover; a smallest near 0 for a planar motion).
    pub scatter: [f64; 3],
    /// The eigenvector of the smallest eigenvalue (the normal of a planar motion).
    pub thinnest: [f64; 3],
    /// The eigenvector of the largest (the axis of a narrow motion).
    pub widest: [f64; 3],
    /// Fraction of the samples nearer the centre than a third of their median distance from it:
    /// none for a turn about one axis (a ring about its centre), a few per cent for a patch of
    /// the sphere (small turns about two axes), seen from the patch's middle.
    pub hollow: f64,
}

/// The cell of a unit direction: band of u_z, sector of the longitude atan2(u_y, u_x) + pi.
#[inline]
pub fn cell(u: &[f64; 3]) -> usize {
    let band = (((u[2] + 1.0) * 0.5 * BANDS as f64) as usize).min(BANDS - 1);
    band * SECTORS + sector(u[0], u[1])
}

const _: () = assert!(SECTORS == 16, "sector() splits each quadrant in four");
/// tan(pi/8) and tan(3 pi/8): the sector boundaries inside a quadrant.
const TAN_1_8: f64 = std::f64::consts::SQRT_2 - 1.0;
const TAN_3_8: f64 = std::f64::consts::SQRT_2 + 1.0;

/// floor(16 (atan2(y, x) + pi) / (2 pi)) by comparisons, without atan2 (the coverage pass's
/// costliest step) and without branches: (-x, -y) reflected into the upper half plane, then
/// turned into the first quadrant, then which of the boundaries at pi/8, pi/4 and 3 pi/8 it
/// passes. On the seam y = 0, x < 0 it gives sector 0.
#[inline]
fn sector(x: f64, y: f64) -> usize {
    let (x, y) = (-x, -y);
    if x == 0.0 && y == 0.0 {
        return SECTORS / 2; // the pole: atan2(0, 0) + pi = pi
    }
    let lower = y < 0.0 || (y == 0.0 && x < 0.0);
    let (x, y) = if lower { (-x, -y) } else { (x, y) };
    let left = x <= 0.0;
    let (a, b) = if left { (y, -x) } else { (x, y) };
    let passed = (b > TAN_1_8 * a) as usize + (b > a) as usize + (b > TAN_3_8 * a) as usize;
    4 * (2 * lower as usize + left as usize) + passed
}

fn direction(mag: &[f64], i: usize, centre: &[f64; 3]) -> Option<[f64; 3]> {
    direction_and_distance(mag, i, centre).map(|(u, _)| u)
}

fn direction_and_distance(mag: &[f64], i: usize, centre: &[f64; 3]) -> Option<([f64; 3], f64)> {
    let d: [f64; 3] = std::array::from_fn(|k| mag[3 * i + k] - centre[k]);
    let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let inverse = 1.0 / norm;
    (norm > 0.0).then(|| (d.map(|v| v * inverse), norm))
}

/// The fraction of `distances` below a third of their median (see [`Coverage::hollow`]).
fn hollow(distances: &mut [f64]) -> f64 {
    if distances.is_empty() {
        return 0.0;
    }
    let mid = distances.len() / 2;
    let (_, median, _) = distances.select_nth_unstable_by(mid, f64::total_cmp);
    let near = *median / 3.0;
    distances.iter().filter(|&&d| d < near).count() as f64 / distances.len() as f64
}

/// Each sample's cell (`CELLS` for a sample at the centre itself; cut short once `cancel` is set).
pub fn cells(mag: &[f64], centre: &[f64; 3], cancel: Option<&AtomicBool>) -> Vec<usize> {
    polled_blocks(mag.len() / 3, cancel)
        .flatten()
        .map(|i| direction(mag, i, centre).map_or(CELLS, |u| cell(&u)))
        .collect()
}

/// The coverage of the directions of `mag` about `centre` (partial once `cancel` is set).
pub fn coverage(mag: &[f64], centre: &[f64; 3], cancel: Option<&AtomicBool>) -> Coverage {
    let mut counts = vec![0; CELLS + 1];
    // The upper triangle of sum u u^T: xx, xy, xz, yy, yz, zz.
    let mut sums = [0.0; 6];
    let mut distances = Vec::with_capacity(mag.len() / 3);
    for i in polled_blocks(mag.len() / 3, cancel).flatten() {
        let Some((u, distance)) = direction_and_distance(mag, i, centre) else {
            counts[CELLS] += 1;
            continue;
        };
        distances.push(distance);
        counts[cell(&u)] += 1;
        let products = [
            u[0] * u[0],
            u[0] * u[1],
            u[0] * u[2],
            u[1] * u[1],
            u[1] * u[2],
            u[2] * u[2],
        ];
        sums.iter_mut().zip(products).for_each(|(s, p)| *s += p);
    }
    let [xx, xy, xz, yy, yz, zz] = sums;
    let scatter = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
    counts.truncate(CELLS);
    let n = (mag.len() / 3).max(1) as f64;
    let eigen = (scatter / n).symmetric_eigen();
    let mut order = [0, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    let axis = |k: usize| std::array::from_fn(|j| eigen.eigenvectors[(j, order[k])]);
    Coverage {
        fraction: counts.iter().filter(|&&c| c > 0).count() as f64 / CELLS as f64,
        counts,
        scatter: order.map(|k| eigen.eigenvalues[k]),
        thinnest: axis(0),
        widest: axis(2),
        hollow: hollow(&mut distances),
    }
}

/// Weights giving each occupied cell the same total weight, n / (occupied cells), split evenly
/// over its samples; a pile-up in one orientation then counts as one cell. Sum: n.
pub fn balance_weights(mag: &[f64], centre: &[f64; 3], cancel: Option<&AtomicBool>) -> Vec<f64> {
    let cells = cells(mag, centre, cancel);
    let mut counts = vec![0usize; CELLS + 1];
    cells.iter().for_each(|&c| counts[c] += 1);
    let occupied = counts.iter().filter(|&&c| c > 0).count() as f64;
    let n = cells.len() as f64;
    cells
        .iter()
        .map(|&c| n / (occupied * counts[c] as f64))
        .collect()
}

/// Smallest scatter eigenvalue of a motion that is not planar (a wobble of +-10 degrees out of
/// a plane gives about 0.015).
pub const PLANAR_MAX: f64 = 0.02;
/// Largest scatter eigenvalue of a motion that is not narrow (a cone of half-angle 27 degrees).
pub const NARROW_MIN: f64 = 0.9;
/// Smallest fraction of cells visited.
pub const MIN_FRACTION: f64 = 0.1;
/// Largest [`Coverage::hollow`] of a turn about one axis: a ring leaves none near its centre; a
/// patch of the sphere filled evenly leaves 5.6 %, a Gaussian blob of directions 7.4 %.
pub const RING_MAX_HOLLOW: f64 = 0.02;

fn shown(v: &[f64; 3]) -> String {
    format!("({:.2}, {:.2}, {:.2})", v[0], v[1], v[2])
}

/// Refuses planar and narrow motion, naming what to record instead.
pub fn check(c: &Coverage) -> Result<()> {
    let eig = format!(
        "[{:.3}, {:.3}, {:.3}]",
        c.scatter[0], c.scatter[1], c.scatter[2]
    );
    if c.scatter[0] < PLANAR_MAX && c.hollow > RING_MAX_HOLLOW {
        // A thin patch of the sphere, not a ring: small turns about two axes.
        return Err(Error::invalid(
            "mag",
            format!(
                "motion through small angles only (the samples fill a patch of the sphere, {:.0} % of \
                 them near its middle, where a turn about one axis leaves none; direction scatter \
                 eigenvalues {eig}, the thinnest along {}: the field along that axis is unobservable)",
                100.0 * c.hollow,
                shown(&c.thinnest)
            ),
            "turns through large angles, pointing each axis through at least a hemisphere (a figure \
             eight, or rolling as well as yawing)",
        ));
    }
    if c.scatter[0] < PLANAR_MAX {
        return Err(Error::invalid(
            "mag",
            format!(
                "motion within a plane (direction scatter eigenvalues {eig}, the thinnest along {}: \
                 the field along that axis is unobservable)",
                shown(&c.thinnest)
            ),
            "motion that also turns the sensor about a second axis (a figure eight, or rolling as well \
             as yawing)",
        ));
    }
    if c.scatter[2] > NARROW_MIN || c.fraction < MIN_FRACTION {
        return Err(Error::invalid(
            "mag",
            format!(
                "narrow motion ({:.0} % of the sphere's cells visited, direction scatter eigenvalues {eig} \
                 about {})",
                100.0 * c.fraction,
                shown(&c.widest)
            ),
            "motion that points each axis through a wide range of directions (at least a hemisphere)",
        ));
    }
    Ok(())
}

/// The two smallest distinct values of a column seen so far and how often each came.
#[derive(Clone, Copy)]
struct Lowest {
    value: f64,
    count: usize,
    next: f64,
    next_count: usize,
}

impl Lowest {
    const EMPTY: Lowest = Lowest {
        value: f64::INFINITY,
        count: 0,
        next: f64::INFINITY,
        next_count: 0,
    };

    #[inline]
    fn add(&mut self, v: f64) {
        if v > self.next {
            return; // nearly every sample: one comparison
        }
        if v < self.value {
            (self.next, self.next_count) = (self.value, self.count);
            (self.value, self.count) = (v, 1);
        } else if v == self.value {
            self.count += 1;
        } else if v < self.next {
            (self.next, self.next_count) = (v, 1);
        } else if v == self.next {
            self.next_count += 1;
        }
    }
}

/// Refuses an axis pinned at one value: its extreme taken by at least 0.5 % of the samples
/// (and 5) and five times as often as the next value in. One pass over the samples (Ctrl-C
/// looked for per block); returns the per-axis midrange.
pub fn check_saturation(mag: &[f64], cancel: Option<&AtomicBool>) -> Result<[f64; 3]> {
    let n = mag.len() / 3;
    // Per axis, the lowest values and the lowest of -v (the highest).
    let mut ends = [[Lowest::EMPTY; 2]; 3];
    for block in polled_blocks(n, cancel) {
        for m in mag[3 * block.start..3 * block.end].chunks_exact(3) {
            for (end, &v) in ends.iter_mut().zip(m) {
                end[0].add(v);
                end[1].add(-v);
            }
        }
    }
    cancel.map_or(Ok(()), check_cancel)?;
    for (axis, end) in ends.iter().enumerate() {
        for (side, e) in end.iter().enumerate() {
            let (at, near) = (e.count, e.next_count);
            if at >= 5 && at as f64 >= 0.005 * n as f64 && at >= 5 * near.max(1) {
                let extreme = if side == 0 { e.value } else { -e.value };
                return Err(Error::invalid(
                    format!("mag[:, {axis}]"),
                    format!("{at} of {n} samples pinned at {extreme} (saturated)"),
                    "samples within the sensor's range (a lower gain, or motion away from strong fields)",
                ));
            }
        }
    }
    Ok(ends.map(|[lo, hi]| 0.5 * (lo.value - hi.value)))
}

/// Largest scatter of the samples about their fitted quadric, relative to their spread
/// (the start's `thickness`), of samples that do follow a surface: a sensor turned in a field
/// gives its noise over the field's radius (under 0.02 for any magnetometer in use), samples of one
/// orientation 0.25-0.45 (Gaussian, uniform or quantised noise; 0.14 with five times the noise on
/// one axis). Free of the samples' offset and units: hard iron and an ADC's offset (offset-binary
/// counts about 32768) are the same shift, which says nothing about the motion.
pub const SINGLE_ORIENTATION: f64 = 0.1;

/// Refuses samples of a single orientation: a cloud of noise that no surface passes through
/// (`thickness` above [`SINGLE_ORIENTATION`]), or no spread at all.
pub fn check_spread(thickness: f64) -> Result<()> {
    if thickness.is_nan() || thickness > SINGLE_ORIENTATION {
        let why = if thickness.is_finite() {
            format!(
                "their scatter about the best-fitting quadric surface is {:.0} % of their spread, above {:.0} %: \
                 a cloud of noise, no turn of the field",
                100.0 * thickness,
                100.0 * SINGLE_ORIENTATION
            )
        } else {
            "no spread at all".to_string()
        };
        return Err(Error::invalid(
            "mag",
            format!("samples of a single orientation ({why})"),
            "samples recorded while the sensor is turned through many orientations",
        ));
    }
    Ok(())
}
