//! The sliding-window statistics behind static-interval detection (the Python
//! `beetlecal.logs.static`): one pass over a log of `n` triaxial samples each, so a 1-hour 1 kHz
//! log is segmented in milliseconds instead of the seconds numpy's cumulative sums take.
//!
//! - [`moving_statistic`]: per sample `i`, a statistic of the centred window
//!   `x[i - w/2 .. i - w/2 + w]` clipped at the ends of the log;
//! - [`runs_below`]: the runs of samples whose statistic is strictly below a threshold;
//! - [`interval_statistics`]: mean and population variance per axis of given intervals;
//! - [`cluster_directions`]: the distinct orientations among the intervals' mean directions.

use crate::error::{check_cancel, try_with_capacity, Error, Result};
use std::sync::atomic::AtomicBool;

/// Samples between two polls of the cancel flag (about a millisecond of work).
const CANCEL_EVERY: usize = 1 << 16;
/// Samples between two exact re-summations of the sliding window: the running sums' rounding
/// error then never builds up over a long log.
const RESUM_EVERY: usize = 1 << 12;

/// What [`moving_statistic`] computes from the per-axis population variance `v` and mean `m` of
/// each window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WindowStatistic {
    /// `v_x + v_y + v_z`: beetlecal's detector statistic.
    VarianceSum,
    /// `sqrt(v_x^2 + v_y^2 + v_z^2)`: imu_tk's (Tedaldi et al., ICRA 2014).
    VarianceNorm,
    /// `sum over axes of (v + m^2)`, the mean square: a gyroscope's rate about its bias.
    MeanSquareSum,
}

impl WindowStatistic {
    /// The names [`WindowStatistic::parse`] accepts, in declaration order.
    pub const NAMES: [&'static str; 3] = ["variance_sum", "variance_norm", "mean_square_sum"];

    /// The statistic named `name` (one of [`WindowStatistic::NAMES`]).
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "variance_sum" => Ok(Self::VarianceSum),
            "variance_norm" => Ok(Self::VarianceNorm),
            "mean_square_sum" => Ok(Self::MeanSquareSum),
            _ => Err(Error::invalid(
                "statistic",
                name,
                format!("one of {}", Self::NAMES.join(", ")),
            )),
        }
    }

    fn of(self, s1: &[f64; 3], s2: &[f64; 3], count: usize, centre: &[f64; 3]) -> f64 {
        let c = count as f64;
        let mut acc = 0.0;
        for k in 0..3 {
            let m = s1[k] / c;
            let v = (s2[k] / c - m * m).max(0.0);
            acc += match self {
                Self::VarianceSum => v,
                Self::VarianceNorm => v * v,
                Self::MeanSquareSum => v + (m + centre[k]) * (m + centre[k]),
            };
        }
        if self == Self::VarianceNorm {
            acc.sqrt()
        } else {
            acc
        }
    }
}

fn mean_of(x: &[[f64; 3]]) -> [f64; 3] {
    let mut m = [0.0; 3];
    add_rows(&mut m, x);
    m.map(|s| s / x.len().max(1) as f64)
}

/// [`mean_of`] a log, looking at `cancel` every [`CANCEL_EVERY`] rows (the same sums, in order).
fn mean_of_polled(x: &[[f64; 3]], cancel: &AtomicBool) -> Result<[f64; 3]> {
    let mut m = [0.0; 3];
    for rows in x.chunks(CANCEL_EVERY) {
        check_cancel(cancel)?;
        add_rows(&mut m, rows);
    }
    Ok(m.map(|s| s / x.len().max(1) as f64))
}

fn add_rows(m: &mut [f64; 3], x: &[[f64; 3]]) {
    for row in x {
        for k in 0..3 {
            m[k] += row[k];
        }
    }
}

/// Sums of `x - centre` and of its square over `x[lo..hi]`.
fn window_sums(x: &[[f64; 3]], lo: usize, hi: usize, centre: &[f64; 3]) -> ([f64; 3], [f64; 3]) {
    let (mut s1, mut s2) = ([0.0; 3], [0.0; 3]);
    for row in &x[lo..hi] {
        for k in 0..3 {
            let d = row[k] - centre[k];
            s1[k] += d;
            s2[k] += d * d;
        }
    }
    (s1, s2)
}

/// Adds (`sign` 1) or removes (-1) one row from the window's sums.
#[inline(always)]
fn slide(s1: &mut [f64; 3], s2: &mut [f64; 3], row: &[f64; 3], centre: &[f64; 3], sign: f64) {
    for k in 0..3 {
        let d = row[k] - centre[k];
        s1[k] += sign * d;
        s2[k] += sign * d * d;
    }
}

/// The statistic `stat` of the window `x[i - w/2 .. i - w/2 + w]` (clipped to `0..n`) of every
/// sample `i`. Sums are taken about the log's mean (well conditioned for offset counts) and
/// re-summed exactly every [`RESUM_EVERY`] samples. `w` must lie in `2..=n`.
pub fn moving_statistic(
    x: &[[f64; 3]],
    w: usize,
    stat: WindowStatistic,
    cancel: &AtomicBool,
) -> Result<Vec<f64>> {
    let n = x.len();
    if w < 2 || w > n {
        return Err(Error::invalid(
            "window",
            w,
            format!("2..={n} samples (at least 2, at most the log's length)"),
        ));
    }
    let centre = mean_of_polled(x, cancel)?;
    let half = w / 2;
    // Filled as computed (not zeroed first: a pass over 8n bytes that no poll interrupts).
    let mut out = try_with_capacity(n, "the moving statistic")?;
    let (mut s1, mut s2) = window_sums(x, 0, w - half, &centre);
    let (mut lo, mut hi) = (0usize, w - half);
    for i in 0..n {
        if i > 0 {
            let (new_lo, new_hi) = (i.saturating_sub(half), (i + w - half).min(n));
            if i % RESUM_EVERY == 0 {
                (s1, s2) = window_sums(x, new_lo, new_hi, &centre);
            } else {
                // the window moves by at most one sample at each end
                if new_lo > lo {
                    slide(&mut s1, &mut s2, &x[lo], &centre, -1.0);
                }
                if new_hi > hi {
                    slide(&mut s1, &mut s2, &x[hi], &centre, 1.0);
                }
            }
            (lo, hi) = (new_lo, new_hi);
            if i % CANCEL_EVERY == 0 {
                check_cancel(cancel)?;
            }
        }
        out.push(stat.of(&s1, &s2, hi - lo, &centre));
    }
    Ok(out)
}

/// The runs `[start, stop)` of samples whose `statistic` is strictly below `threshold` (NaN is
/// never below), keeping those of at least `min_len` samples; also how many shorter runs were
/// dropped.
pub fn runs_below(
    statistic: &[f64],
    threshold: f64,
    min_len: usize,
    cancel: &AtomicBool,
) -> Result<(Vec<usize>, Vec<usize>, usize)> {
    let (mut start, mut stop, mut dropped) = (Vec::new(), Vec::new(), 0usize);
    let mut open: Option<usize> = None;
    for (i, &s) in statistic.iter().enumerate() {
        if i % CANCEL_EVERY == 0 {
            check_cancel(cancel)?;
        }
        match (s < threshold, open) {
            (true, None) => open = Some(i),
            (false, Some(a)) => {
                if i - a >= min_len {
                    start.push(a);
                    stop.push(i);
                } else {
                    dropped += 1;
                }
                open = None;
            }
            _ => {}
        }
    }
    if let Some(a) = open {
        if statistic.len() - a >= min_len {
            start.push(a);
            stop.push(statistic.len());
        } else {
            dropped += 1;
        }
    }
    Ok((start, stop, dropped))
}

/// (means, population variances per axis), one row per interval.
pub type IntervalStatistics = (Vec<[f64; 3]>, Vec<[f64; 3]>);

/// Mean and population variance per axis of each interval `x[start[j]..stop[j]]` (two passes,
/// exact); every interval must be non-empty and inside the log.
pub fn interval_statistics(
    x: &[[f64; 3]],
    start: &[usize],
    stop: &[usize],
    cancel: &AtomicBool,
) -> Result<IntervalStatistics> {
    if start.len() != stop.len() {
        return Err(Error::invalid(
            "stop",
            format!("{} values", stop.len()),
            format!("as many as start ({})", start.len()),
        ));
    }
    let (mut means, mut vars) = (
        Vec::with_capacity(start.len()),
        Vec::with_capacity(start.len()),
    );
    let mut done = 0usize;
    for (&lo, &hi) in start.iter().zip(stop) {
        if lo >= hi || hi > x.len() {
            return Err(Error::invalid(
                "start, stop",
                format!("[{lo}, {hi})"),
                format!("a non-empty interval inside 0..{}", x.len()),
            ));
        }
        let mean = mean_of(&x[lo..hi]);
        let (_, s2) = window_sums(x, lo, hi, &mean);
        means.push(mean);
        vars.push(s2.map(|s| s / (hi - lo) as f64));
        done += hi - lo;
        if done >= CANCEL_EVERY {
            check_cancel(cancel)?;
            done = 0;
        }
    }
    Ok((means, vars))
}

/// Leader clustering of unit vectors `u` (the intervals' mean directions, in time order): each
/// joins the existing cluster whose leader (its first member) is nearest, the largest cosine (the
/// first such leader on a tie), if that cosine is at least `cos_tol`; else it leads a new cluster.
/// Returns the label (0.., in order of first appearance) of each vector.
pub fn cluster_directions(u: &[[f64; 3]], cos_tol: f64, cancel: &AtomicBool) -> Result<Vec<usize>> {
    let mut leaders: Vec<[f64; 3]> = Vec::new();
    let mut labels = Vec::with_capacity(u.len());
    let mut work = 0usize;
    for v in u {
        let mut best: Option<(usize, f64)> = None;
        for (j, l) in leaders.iter().enumerate() {
            let cos = v[0] * l[0] + v[1] * l[1] + v[2] * l[2];
            if best.is_none_or(|(_, b)| cos > b) {
                best = Some((j, cos));
            }
        }
        match best {
            Some((j, cos)) if cos >= cos_tol => labels.push(j),
            _ => {
                labels.push(leaders.len());
                leaders.push(*v);
            }
        }
        work += leaders.len();
        if work >= CANCEL_EVERY {
            check_cancel(cancel)?;
            work = 0;
        }
    }
    Ok(labels)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::never_cancelled;

    /// Two passes per window (the exact mean first): no cancellation, whatever the offset.
    fn brute(x: &[[f64; 3]], w: usize, stat: WindowStatistic) -> Vec<f64> {
        let n = x.len();
        (0..n)
            .map(|i| {
                let lo = i.saturating_sub(w / 2);
                let hi = (i + w - w / 2).min(n);
                let m = mean_of(&x[lo..hi]);
                let (_, s2) = window_sums(x, lo, hi, &m);
                let v = s2.map(|s| s / (hi - lo) as f64);
                match stat {
                    WindowStatistic::VarianceSum => v.iter().sum(),
                    WindowStatistic::VarianceNorm => v.iter().map(|a| a * a).sum::<f64>().sqrt(),
                    WindowStatistic::MeanSquareSum => (0..3).map(|k| v[k] + m[k] * m[k]).sum(),
                }
            })
            .collect()
    }

    fn log(n: usize) -> Vec<[f64; 3]> {
        (0..n)
            .map(|i| {
                let t = i as f64;
                [
                    32768.0 + (t * 0.37).sin() * 3.0,
                    (t * 0.11).cos() * 9.8,
                    if i % 1000 < 500 {
                        0.01 * (t * 1.3).sin()
                    } else {
                        5.0
                    },
                ]
            })
            .collect()
    }

    #[test]
    fn sliding_sums_match_the_brute_force_window_for_every_statistic() {
        let x = log(4_500); // past one re-summation (RESUM_EVERY)
        for stat in [
            WindowStatistic::VarianceSum,
            WindowStatistic::VarianceNorm,
            WindowStatistic::MeanSquareSum,
        ] {
            for w in [2, 3, 101, 777, 4_500] {
                let fast = moving_statistic(&x, w, stat, never_cancelled()).unwrap();
                let slow = brute(&x, w, stat);
                for (a, b) in fast.iter().zip(&slow) {
                    // relative 1e-9, or 1e-12 of the offset's square for a near-zero variance
                    assert!(
                        (a - b).abs() <= 1e-9 * b.abs() + 1e-12 * 32768.0f64.powi(2),
                        "{stat:?} w={w}: {a} vs {b}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_window_outside_2_to_n_is_refused_with_the_field_named() {
        let x = log(10);
        for w in [0, 1, 11] {
            let e = moving_statistic(&x, w, WindowStatistic::VarianceSum, never_cancelled());
            assert!(e.unwrap_err().to_string().starts_with("window: got"));
        }
        assert!(WindowStatistic::parse("median").is_err());
    }

    #[test]
    fn runs_are_half_open_and_short_ones_counted() {
        let s = [0.0, 0.0, 5.0, 0.0, 5.0, f64::NAN, 0.0, 0.0, 0.0];
        let (a, b, d) = runs_below(&s, 1.0, 2, never_cancelled()).unwrap();
        assert_eq!((a, b, d), (vec![0, 6], vec![2, 9], 1));
    }

    #[test]
    fn interval_statistics_are_exact_and_bounds_checked() {
        let x = log(3000);
        let (m, v) = interval_statistics(&x, &[0, 100], &[10, 3000], never_cancelled()).unwrap();
        let mean = mean_of(&x[100..3000]);
        assert_eq!(m[1], mean);
        let (_, s2) = window_sums(&x, 100, 3000, &mean);
        assert_eq!(v[1], s2.map(|s| s / 2900.0));
        assert!(interval_statistics(&x, &[5], &[5], never_cancelled()).is_err());
        assert!(interval_statistics(&x, &[0], &[3001], never_cancelled()).is_err());
    }

    #[test]
    fn directions_join_the_nearest_leader_within_the_tolerance() {
        let c5 = 5f64.to_radians().cos();
        let (a, b) = (4f64.to_radians(), 8f64.to_radians());
        let u = [
            [0.0, 0.0, 1.0],
            [a.sin(), 0.0, a.cos()], // 4 deg from leader 0: joins it
            [b.sin(), 0.0, b.cos()], // 8 deg from leader 0: a new leader
            [1.0, 0.0, 0.0],
            [(6f64.to_radians()).sin(), 0.0, (6f64.to_radians()).cos()], // nearer leader 2 (2 deg)
            [0.0, 0.0, -1.0],
        ];
        let labels = cluster_directions(&u, c5, never_cancelled()).unwrap();
        assert_eq!(labels, vec![0, 0, 1, 2, 1, 3]);
        assert!(cluster_directions(&[], c5, never_cancelled())
            .unwrap()
            .is_empty());
    }
}
