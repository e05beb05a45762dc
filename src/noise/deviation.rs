//! The sums of squared differences of the phase x (NIST SP 1065 eqs. 11, 14, 20, 25), O(n) per
//! tau and no allocation per tau. The overlapping, Hadamard and total sums are tiled: a block of
//! the phase is read once for every short tau while it is in cache, and blocks are shared out
//! among the threads; long taus (multiples of a block) are walked in strides of a tau, so that
//! a run of up to GROUP_SPAN octaves reads the phase from memory once, not once per tau. The modified sum runs along each tau (a recurrence, as allantools' cumsum).

use super::Kind;
use crate::error::{Error, Result};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// Phase samples per cache block (8 KiB: the three streams of a short tau, within three blocks,
/// stay in a core's 32 KiB L1 cache).
const BLOCK: usize = 1024;
/// Blocks per parallel task.
const BLOCKS_PER_TASK: usize = 64;
/// The widest ratio of the factors of one strided walk: its window, 2 x 8 + 1 blocks (136 KiB),
/// stays in a core's L2 cache.
const GROUP_SPAN: usize = 8;
/// Blocks of one piece of a strided walk.
const WALK_STEPS: usize = 256;
/// Independent partial sums of the difference kernels.
const LANES: usize = 16;
/// Steps of the modified recurrence between looks at the cancel flag.
const POLL_STEPS: usize = 1 << 16;

pub fn cancelled() -> Error {
    Error::Cancelled
}

/// Sum over i of (a[i] - 2 b[i] + c[i])^2 (first differences of the averages, Allan).
fn second_differences(a: &[f64], b: &[f64], c: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, checked just above.
        return unsafe { second_differences_avx2(a, b, c) };
    }
    second_differences_portable(a, b, c)
}

/// The same loop compiled for AVX2 (4 lanes a vector instead of 2; the same operations in the
/// same order, so the same bits: Rust does not contract a * b + c into an FMA).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn second_differences_avx2(a: &[f64], b: &[f64], c: &[f64]) -> f64 {
    second_differences_portable(a, b, c)
}

#[inline(always)]
fn second_differences_portable(a: &[f64], b: &[f64], c: &[f64]) -> f64 {
    let n = a.len().min(b.len()).min(c.len());
    let (a, b, c) = (&a[..n], &b[..n], &c[..n]);
    // LANES independent sums: four vectors of four, enough to cover the latency of an addition.
    let mut acc = [0.0f64; LANES];
    let mut i = 0;
    while i + LANES <= n {
        let (a8, b8, c8) = (&a[i..i + LANES], &b[i..i + LANES], &c[i..i + LANES]);
        for l in 0..LANES {
            let v = c8[l] - 2.0 * b8[l] + a8[l];
            acc[l] += v * v;
        }
        i += LANES;
    }
    for k in i..n {
        let v = c[k] - 2.0 * b[k] + a[k];
        acc[0] += v * v;
    }
    acc.iter().sum()
}

/// Sum over i of (d[i] - 3 c[i] + 3 b[i] - a[i])^2 (Hadamard's third differences).
fn third_differences(a: &[f64], b: &[f64], c: &[f64], d: &[f64]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2, checked just above.
        return unsafe { third_differences_avx2(a, b, c, d) };
    }
    third_differences_portable(a, b, c, d)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn third_differences_avx2(a: &[f64], b: &[f64], c: &[f64], d: &[f64]) -> f64 {
    third_differences_portable(a, b, c, d)
}

#[inline(always)]
fn third_differences_portable(a: &[f64], b: &[f64], c: &[f64], d: &[f64]) -> f64 {
    let n = a.len().min(b.len()).min(c.len()).min(d.len());
    let (a, b, c, d) = (&a[..n], &b[..n], &c[..n], &d[..n]);
    let mut acc = [0.0f64; LANES];
    let mut i = 0;
    while i + LANES <= n {
        let (a8, b8, c8, d8) = (
            &a[i..i + LANES],
            &b[i..i + LANES],
            &c[i..i + LANES],
            &d[i..i + LANES],
        );
        for l in 0..LANES {
            let v = d8[l] - 3.0 * c8[l] + 3.0 * b8[l] - a8[l];
            acc[l] += v * v;
        }
        i += LANES;
    }
    for k in i..n {
        let v = d[k] - 3.0 * c[k] + 3.0 * b[k] - a[k];
        acc[0] += v * v;
    }
    acc.iter().sum()
}

/// x*, the phase reflected at both ends (SP 1065 eq. 25): x*(-j) = 2 x(0) - x(j),
/// x*(n-1+j) = 2 x(n-1) - x(n-1-j).
fn reflected(x: &[f64], i: isize) -> f64 {
    let last = x.len() as isize - 1;
    if i < 0 {
        2.0 * x[0] - x[(-i) as usize]
    } else if i > last {
        2.0 * x[last as usize] - x[(2 * last - i) as usize]
    } else {
        x[i as usize]
    }
}

/// Sum over centres c in [lo, hi) of (x*(c-m) - 2 x(c) + x*(c+m))^2 (total deviation).
fn total_block(x: &[f64], m: usize, lo: usize, hi: usize) -> f64 {
    let scalar = |from: usize, to: usize| -> f64 {
        (from..to)
            .map(|c| {
                let (c, mi) = (c as isize, m as isize);
                let v = reflected(x, c - mi) - 2.0 * x[c as usize] + reflected(x, c + mi);
                v * v
            })
            .sum()
    };
    // Centres whose neighbours both lie inside the record need no reflection.
    let (inner_lo, inner_hi) = (lo.max(m), hi.min(x.len().saturating_sub(m)));
    if inner_lo >= inner_hi {
        return scalar(lo, hi);
    }
    let (a, b, c) = (
        &x[inner_lo - m..inner_hi - m],
        &x[inner_lo..inner_hi],
        &x[inner_lo + m..inner_hi + m],
    );
    scalar(lo, inner_lo) + second_differences(a, b, c) + scalar(inner_hi, hi)
}

/// The terms of `kind`'s sum at factor m over the index range [lo, hi), clipped to its domain.
fn block_sum(kind: Kind, x: &[f64], m: usize, lo: usize, hi: usize) -> f64 {
    let n = x.len();
    match kind {
        Kind::Overlapping => {
            let hi = hi.min(n.saturating_sub(2 * m));
            if lo >= hi {
                return 0.0;
            }
            second_differences(&x[lo..hi], &x[lo + m..hi + m], &x[lo + 2 * m..hi + 2 * m])
        }
        Kind::Hadamard => {
            let hi = hi.min(n.saturating_sub(3 * m));
            if lo >= hi {
                return 0.0;
            }
            let s = |k: usize| &x[lo + k * m..hi + k * m];
            third_differences(s(0), s(1), s(2), s(3))
        }
        Kind::Total => {
            let (lo, hi) = (lo.max(1), hi.min(n.saturating_sub(1)));
            if lo >= hi {
                return 0.0;
            }
            total_block(x, m, lo, hi)
        }
        Kind::Modified => unreachable!("the modified sum is a recurrence, not tiled"),
    }
}

/// The tiled sums of `kind` at every factor of `ms`, threads sharing the blocks out; the
/// partial sums of the tasks are added in their order, so the answer does not depend on the
/// number of threads.
fn tiled_sums(
    kind: Kind,
    x: &[f64],
    ms: &[usize],
    out: &mut [f64],
    cancel: &AtomicBool,
) -> Result<()> {
    let task = BLOCK * BLOCKS_PER_TASK;
    let tasks = x.len().div_ceil(task);
    let partials: Vec<Result<Vec<f64>>> = (0..tasks)
        .into_par_iter()
        .map(|t| {
            let mut sums = vec![0.0; ms.len()];
            let end = ((t + 1) * task).min(x.len());
            for lo in (t * task..end).step_by(BLOCK) {
                if cancel.load(Ordering::Relaxed) {
                    return Err(cancelled());
                }
                let hi = (lo + BLOCK).min(end);
                for (sum, &m) in sums.iter_mut().zip(ms) {
                    *sum += block_sum(kind, x, m, lo, hi);
                }
            }
            Ok(sums)
        })
        .collect();
    out.fill(0.0);
    for partial in partials {
        for (o, p) in out.iter_mut().zip(partial?) {
            *o += p;
        }
    }
    Ok(())
}

/// Factors of `ms` (ascending) split into runs that a strided walk serves together: runs of
/// multiples of BLOCK, each a multiple of its run's first and at most GROUP_SPAN times it. The
/// rest (short factors, whose three streams lie within a few blocks) are tiled in order.
fn walk_groups(ms: &[usize]) -> (Vec<usize>, Vec<Vec<usize>>) {
    let (mut tiled, mut groups): (Vec<usize>, Vec<Vec<usize>>) = (Vec::new(), Vec::new());
    for &m in ms {
        if m < BLOCK || m % BLOCK != 0 {
            tiled.push(m);
            continue;
        }
        match groups.last_mut() {
            Some(g) if m % g[0] == 0 && m <= GROUP_SPAN * g[0] => g.push(m),
            _ => groups.push(vec![m]),
        }
    }
    (tiled, groups)
}

/// The tiled sums of `kind` at the factors of `group`, the blocks visited by strides of its
/// first factor m1: block lo + k m1 then needs the blocks lo + (k + 2 m / m1) m1, which later
/// steps read again while they are in cache, so the phase comes from memory once per group
/// instead of once per factor. Threads share the start blocks out; partial sums are added in
/// their order (the answer does not depend on the number of threads).
fn strided_sums(kind: Kind, x: &[f64], group: &[usize], cancel: &AtomicBool) -> Result<Vec<f64>> {
    let stride = group[0];
    // Pieces of walks (first block, steps): enough of them for the threads even for a stride of
    // one block, long enough that refilling the window at their starts costs little.
    let pieces: Vec<(usize, usize)> = (0..stride)
        .step_by(BLOCK)
        .flat_map(|start| {
            let steps = (x.len().saturating_sub(start)).div_ceil(stride);
            (0..steps)
                .step_by(WALK_STEPS)
                .map(move |k| (start + k * stride, WALK_STEPS.min(steps - k)))
        })
        .collect();
    let partials: Vec<Result<Vec<f64>>> = pieces
        .par_iter()
        .map(|&(first, steps)| {
            if cancel.load(Ordering::Relaxed) {
                return Err(cancelled());
            }
            let mut sums = vec![0.0; group.len()];
            for lo in (first..x.len()).step_by(stride).take(steps) {
                let hi = (lo + BLOCK).min(x.len());
                for (sum, &m) in sums.iter_mut().zip(group) {
                    *sum += block_sum(kind, x, m, lo, hi);
                }
            }
            Ok(sums)
        })
        .collect();
    let mut out = vec![0.0; group.len()];
    for partial in partials {
        for (o, p) in out.iter_mut().zip(partial?) {
            *o += p;
        }
    }
    Ok(out)
}

/// The modified sum at factor m (SP 1065 eq. 14, as allantools `mdev`): v_0 is the sum of the
/// first m second differences, v_{j+1} = v_j + x(j+3m) - 3 x(j+2m) + 3 x(j+m) - x(j); the
/// answer is the sum of the v_j^2, j = 0 .. n - 3m.
fn modified_sum(x: &[f64], m: usize, cancel: &AtomicBool) -> Result<f64> {
    let n = x.len();
    let mut v = 0.0;
    for i in 0..m {
        v += x[i + 2 * m] - 2.0 * x[i + m] + x[i];
    }
    let mut sum = v * v;
    let steps = n - 3 * m;
    for start in (0..steps).step_by(POLL_STEPS) {
        if cancel.load(Ordering::Relaxed) {
            return Err(cancelled());
        }
        for j in start..(start + POLL_STEPS).min(steps) {
            v += x[j + 3 * m] - 3.0 * x[j + 2 * m] + 3.0 * x[j + m] - x[j];
            sum += v * v;
        }
    }
    Ok(sum)
}

/// The sums of squares of `kind` at every factor of `ms` (each m must leave terms: see
/// `taus::term_count`), written to `out`.
pub fn sums(
    kind: Kind,
    x: &[f64],
    ms: &[usize],
    out: &mut [f64],
    cancel: &AtomicBool,
) -> Result<()> {
    if kind != Kind::Modified {
        let (tiled, groups) = walk_groups(ms);
        let mut found = vec![0.0; tiled.len()];
        tiled_sums(kind, x, &tiled, &mut found, cancel)?;
        let mut by_factor: Vec<(usize, f64)> = tiled.into_iter().zip(found).collect();
        for group in &groups {
            by_factor.extend(
                group
                    .iter()
                    .copied()
                    .zip(strided_sums(kind, x, group, cancel)?),
            );
        }
        for (o, &m) in out.iter_mut().zip(ms) {
            *o = by_factor
                .iter()
                .find(|(f, _)| *f == m)
                .map_or(0.0, |(_, s)| *s);
        }
        return Ok(());
    }
    out.par_iter_mut()
        .zip(ms.par_iter())
        .try_for_each(|(o, &m)| modified_sum(x, m, cancel).map(|s| *o = s))
}

/// The deviation from its sum of squares at factor m, rate `rate_hz`, `n` phase samples and
/// `terms` terms (allantools' normalisations).
pub fn deviation(kind: Kind, sum: f64, m: usize, n: usize, terms: usize, rate_hz: f64) -> f64 {
    let (mf, tau) = (m as f64, m as f64 / rate_hz);
    match kind {
        Kind::Overlapping => (sum / (2.0 * terms as f64)).sqrt() / mf * rate_hz,
        Kind::Hadamard => (sum / 6.0 / terms as f64).sqrt() / ((1.0 / rate_hz) * mf),
        Kind::Modified => (sum / (2.0 * mf * mf * tau * tau * terms as f64)).sqrt(),
        Kind::Total => (sum / (2.0 * tau * tau * (n as f64 - 2.0))).sqrt(),
    }
}

#[cfg(test)]
mod kernel_tests {
    use super::*;

    #[test]
    fn the_avx2_kernels_give_the_portable_bits() {
        let x: Vec<f64> = (0..1003)
            .map(|i| ((i * 7919) % 1013) as f64 * 0.37 - 100.0)
            .collect();
        let (a, b, c, d) = (&x[0..990], &x[3..993], &x[6..996], &x[9..999]);
        assert_eq!(
            second_differences(a, b, c).to_bits(),
            second_differences_portable(a, b, c).to_bits()
        );
        assert_eq!(
            third_differences(a, b, c, d).to_bits(),
            third_differences_portable(a, b, c, d).to_bits()
        );
    }
}
