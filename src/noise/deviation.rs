//! The sums of squared differences of the phase x (NIST SP 1065 eqs. 11, 14, 20, 25), O(n) per
//! tau and no allocation per tau. The overlapping, Hadamard and total sums are tiled: a block of
//! the phase is read once for every short tau while it is in cache, and blocks are shared out
//! among the threads; long taus (multiples of a block) are walked in strides of a tau, so that
//! a run of factors within a ratio of GROUP_SPAN reads the phase from memory once, not once per
//! tau. Within a block, the overlapping sums of an octave chain m, 2m, 4m, ... share their
//! streams (one fused pass, where AVX2 and FMA run). The modified sum runs along each tau (a recurrence, as
//! allantools' cumsum).

use super::Kind;
use crate::error::{Error, Result};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// Phase samples per cache block (8 KiB: the three streams of a short tau, within three blocks,
/// stay in a core's 32 KiB L1 cache).
const BLOCK: usize = 1024;
/// Blocks per parallel task.
const BLOCKS_PER_TASK: usize = 64;
/// The widest ratio of the factors of one strided walk: its window, 2 x 64 + 1 blocks (~1 MiB),
/// stays in a core's L2 and the shared L3 cache. Octave taus of 10^7 samples then take two walks
/// a column (1024 .. 65536, 131072 .. 2^22) instead of four at a span of 8, which read the phase
/// from memory twice as often: 0.238 s against 0.259 s for 3 columns, one core (best of 5, mean
/// of 6 alternating runs); 128 and 512 were slower than 64.
const GROUP_SPAN: usize = 64;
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
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the processor has AVX2 and FMA, checked just above.
        return unsafe { second_differences_fma(a, b, c) };
    }
    second_differences_portable(a, b, c)
}

/// The same sum with fused multiply-adds, (a + c) - 2 b and acc + v v each rounded once: three
/// vector operations a term instead of five, the sum the portable loop's to a few ulps per term
/// (closer to exact, not the same bits), in the same LANES partial sums.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn second_differences_fma(a: &[f64], b: &[f64], c: &[f64]) -> f64 {
    use std::arch::x86_64::*;
    let n = a.len().min(b.len()).min(c.len());
    let minus_two = _mm256_set1_pd(-2.0);
    let mut acc = [_mm256_setzero_pd(); LANES / 4];
    let mut i = 0;
    while i + LANES <= n {
        for (l, sum) in acc.iter_mut().enumerate() {
            let k = i + 4 * l;
            // SAFETY: k + 4 <= i + LANES <= n, within each of the three slices.
            let (va, vb, vc) = unsafe {
                let load = |s: &[f64]| _mm256_loadu_pd(s.as_ptr().add(k));
                (load(a), load(b), load(c))
            };
            let v = _mm256_fmadd_pd(minus_two, vb, _mm256_add_pd(va, vc));
            *sum = _mm256_fmadd_pd(v, v, *sum);
        }
        i += LANES;
    }
    let mut lanes = [0.0f64; LANES];
    for (l, sum) in acc.iter().enumerate() {
        // SAFETY: lanes has room for LANES / 4 vectors of 4.
        unsafe { _mm256_storeu_pd(lanes.as_mut_ptr().add(4 * l), *sum) };
    }
    for k in i..n {
        let v = (-2.0f64).mul_add(b[k], a[k] + c[k]);
        lanes[0] = v.mul_add(v, lanes[0]);
    }
    lanes.iter().sum()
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

/// Factors that one pass over a block serves at most: an octave chain m, 2m, 4m, ..., in which
/// the far stream x(i + 2m) of one factor is the middle stream of the next, so a term costs
/// about one load instead of three (the loads bounded the one-factor kernel). Eight partial
/// sums and the three streams fill 12 of the 16 vector registers.
const CHAIN: usize = 8;

/// The sums of `kind` over the block [lo, hi) at every factor of `ms`, added to `sums`:
/// overlapping octave chains in one pass each where the fused kernel runs, the rest (and every
/// factor on other processors) one factor at a time.
fn block_sums(kind: Kind, x: &[f64], ms: &[usize], lo: usize, hi: usize, sums: &mut [f64]) {
    let mut k = 0;
    while k < ms.len() {
        let run = if kind == Kind::Overlapping {
            octave_run(&ms[k..])
        } else {
            1
        };
        // Near the end of the record the longest factors of a chain run out of terms first:
        // the factors whose terms cover the block still run fused, the rest one at a time.
        let fused = ms[k..k + run]
            .iter()
            .take_while(|&&m| hi + 2 * m <= x.len())
            .count();
        let (chain, chain_sums) = (&ms[k..k + fused], &mut sums[k..k + fused]);
        let done = octave_chain_sums(x, chain, lo, hi, chain_sums);
        let alone = if done { k + fused } else { k };
        for (sum, &m) in sums[alone..k + run].iter_mut().zip(&ms[alone..k + run]) {
            *sum += block_sum(kind, x, m, lo, hi);
        }
        k += run;
    }
}

/// The length of the octave chain that `ms` starts with, cut so that a long chain splits into
/// pieces of nearly equal length, each at most CHAIN (10 factors run as 5 + 5, not 8 + 2).
fn octave_run(ms: &[usize]) -> usize {
    let whole = 1 + ms.windows(2).take_while(|w| w[1] == 2 * w[0]).count();
    let pieces = whole.div_ceil(CHAIN);
    whole.div_ceil(pieces)
}

/// The overlapping sums over [lo, hi) at the chain `ms` (each factor twice the one before,
/// hi + 2 ms[last] <= x.len()) added to `sums`, by the fused kernel; false (nothing added) where
/// it does not run: no AVX2 and FMA, or a chain of fewer than 4 factors (whose loop would wait
/// on the 4-cycle latency of each sum's multiply-add, not on the two multiply-add units) or
/// more than CHAIN.
fn octave_chain_sums(x: &[f64], ms: &[usize], lo: usize, hi: usize, sums: &mut [f64]) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the processor has AVX2 and FMA, checked just above.
        match ms.len() {
            4 => unsafe { octave_chain_fma::<4>(x, ms[0], lo, hi, sums) },
            5 => unsafe { octave_chain_fma::<5>(x, ms[0], lo, hi, sums) },
            6 => unsafe { octave_chain_fma::<6>(x, ms[0], lo, hi, sums) },
            7 => unsafe { octave_chain_fma::<7>(x, ms[0], lo, hi, sums) },
            8 => unsafe { octave_chain_fma::<8>(x, ms[0], lo, hi, sums) },
            _ => return false,
        }
        return true;
    }
    let _ = (x, ms, lo, hi, sums);
    false
}

/// The fused kernel of a chain of K factors m 2^k: per 4 samples, x(i) and x(i + m) once, then
/// one load x(i + 2^(k+1) m) per factor; each term as in [`second_differences_fma`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn octave_chain_fma<const K: usize>(
    x: &[f64],
    m: usize,
    lo: usize,
    hi: usize,
    sums: &mut [f64],
) {
    use std::arch::x86_64::*;
    assert!(hi + (m << K) <= x.len() && sums.len() == K);
    let (p, minus_two) = (x.as_ptr(), _mm256_set1_pd(-2.0));
    let mut acc = [_mm256_setzero_pd(); K];
    let mut i = lo;
    while i + 4 <= hi {
        // SAFETY: the furthest read, i + (m << K) + 3, is below hi + (m << K) <= x.len().
        let (a, mut b) = unsafe { (_mm256_loadu_pd(p.add(i)), _mm256_loadu_pd(p.add(i + m))) };
        for (k, sum) in acc.iter_mut().enumerate() {
            // SAFETY: as above, k + 1 <= K.
            let c = unsafe { _mm256_loadu_pd(p.add(i + (m << (k + 1)))) };
            let v = _mm256_fmadd_pd(minus_two, b, _mm256_add_pd(a, c));
            *sum = _mm256_fmadd_pd(v, v, *sum);
            b = c;
        }
        i += 4;
    }
    for (k, (sum, vector)) in sums.iter_mut().zip(acc).enumerate() {
        let mut lanes = [0.0f64; 4];
        // SAFETY: lanes holds one vector of 4.
        unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), vector) };
        let mk = m << k;
        for j in i..hi {
            let v = (-2.0f64).mul_add(x[j + mk], x[j] + x[j + 2 * mk]);
            lanes[0] = v.mul_add(v, lanes[0]);
        }
        *sum += lanes.iter().sum::<f64>();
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
                block_sums(kind, x, ms, lo, hi, &mut sums);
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
                // The one block of the next step that no step before it read: it comes from
                // memory, at an address no hardware prefetcher can guess (unless the walk runs
                // block after block, where the prefetchers follow it unaided).
                if stride > BLOCK {
                    prefetch_block(x, lo + stride + 2 * group[group.len() - 1]);
                }
                block_sums(kind, x, group, lo, hi, &mut sums);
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

/// Asks for x[at..at + BLOCK] (what of it exists) to be brought into the caches.
fn prefetch_block(x: &[f64], at: usize) {
    const LINE: usize = 64 / std::mem::size_of::<f64>();
    #[cfg(target_arch = "x86_64")]
    for i in (at..(at + BLOCK).min(x.len())).step_by(LINE) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: a prefetch reads nothing and cannot fault; the address lies inside x anyway.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(x.as_ptr().add(i).cast()) };
    }
    let _ = (x, at);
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
    fn the_fused_kernels_give_the_portable_sums() {
        let x: Vec<f64> = (0..1003)
            .map(|i| ((i * 7919) % 1013) as f64 * 0.37 - 100.0)
            .collect();
        let (a, b, c, d) = (&x[0..990], &x[3..993], &x[6..996], &x[9..999]);
        // The fused kernel rounds each term once or twice less: the same sum to a few ulps.
        for len in [0, 5, 16, 17, 990] {
            let (fast, portable) = (
                second_differences(&a[..len], &b[..len], &c[..len]),
                second_differences_portable(&a[..len], &b[..len], &c[..len]),
            );
            assert!(
                (fast - portable).abs() <= 1e-14 * portable.abs(),
                "{len}: {fast} vs {portable}"
            );
        }
        let cases = [
            (1, 5, 0, 37),
            (3, 4, 5, 906),
            (2, 5, 3, 3),
            (1, 3, 0, 990),
            (1, 6, 2, 700),
            (1, 7, 1, 801),
            (2, 7, 0, 490),
            (1, 8, 0, 745),
            // Past the end for the longest factors: the first five fused, the last three alone.
            (1, 8, 100, 940),
        ];
        for (m, chain, lo, hi) in cases {
            let ms: Vec<usize> = (0..chain).map(|k| m << k).collect();
            let mut fused = vec![0.0; chain];
            block_sums(Kind::Overlapping, &x, &ms, lo, hi, &mut fused);
            for (sum, &m) in fused.iter().zip(&ms) {
                let hi = hi.min(x.len() - 2 * m);
                let portable = second_differences_portable(
                    &x[lo..hi],
                    &x[lo + m..hi + m],
                    &x[lo + 2 * m..hi + 2 * m],
                );
                assert!(
                    (sum - portable).abs() <= 1e-14 * portable.abs(),
                    "m {m}: {sum} vs {portable}"
                );
            }
        }
        // Long octave runs split evenly: pieces of 4 to 8 factors, none left short.
        let octaves = |len: usize| (0..len).map(|k| 1usize << k).collect::<Vec<_>>();
        let runs: Vec<usize> = [5, 6, 7, 8, 9, 10, 17]
            .map(|len| octave_run(&octaves(len)))
            .to_vec();
        assert_eq!(runs, [5, 6, 7, 8, 5, 5, 6]);
        assert_eq!(octave_run(&[1, 2, 4, 9, 18]), 3);
        assert_eq!(
            third_differences(a, b, c, d).to_bits(),
            third_differences_portable(a, b, c, d).to_bits()
        );
    }
}
